"""Executors: where the (model, fold) pairs of :func:`baselines.reproduce.reproduce` run.

A :class:`Task` is a picklable top-level function with picklable arguments (ids, a config dict, paths), plus
arguments that only an in-process run gets (the loaded dataset, progress bars, the log). An executor runs tasks and
yields an :class:`Outcome` per task as it finishes:

- :class:`LocalExecutor` (the default): one task after another in this process, with the local-only arguments; an
  exception propagates at once (fail fast, exactly as ``reproduce`` always behaved).
- :class:`RayExecutor`: each task is one Ray task with the requested CPUs/GPUs, on a local Ray instance or a running
  cluster. A task that raises (or whose worker dies) is submitted once more; if that fails too its outcome carries
  the error, and the other tasks go on. Workers must have the project installed the same way as the driver.

Ray is optional (``pip install -e ".[ray]"``); it is imported only when a :class:`RayExecutor` is made.
"""

from __future__ import annotations

import math
import os
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from bimanual_bench.errors import BimanualBenchError

from .devices import pick_device

EXECUTORS = ("local", "ray")
RAY_INSTALL_HINT = 'pip install -e ".[ray]"'


class ExecutorError(BimanualBenchError, ValueError):
    """Bad executor options, Ray missing, or a cluster that cannot run a task."""


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn(**kwargs)`` remotely, ``fn(**kwargs, **local_kwargs)`` in process."""

    key: Any  # what the caller knows the task by, e.g. (model, fold)
    label: str  # for logs and reports, e.g. "reference fold 2"
    fn: Callable[..., Any]
    kwargs: dict
    local_kwargs: dict = field(default_factory=dict)


@dataclass
class Outcome:
    """A finished task: its return ``value``, or the ``error`` (``Type: message``) of its last attempt."""

    task: Task
    value: Any = None
    error: str | None = None
    traceback: str | None = None
    attempts: int = 1

    @property
    def ok(self) -> bool:
        return self.error is None


class Executor:
    """Runs tasks; :meth:`run` yields outcomes in completion order."""

    name = "executor"
    remote = False  # True: tasks run in other processes, maybe on other machines
    threads: int | None = None  # torch threads each task sets (None: leave the process's setting)

    def resolve_device(self, device: str | None) -> str:
        raise NotImplementedError

    def describe(self) -> str:
        return self.name

    def run(self, tasks: Sequence[Task], log: Callable[[str], None] = print) -> Iterator[Outcome]:
        raise NotImplementedError


class LocalExecutor(Executor):
    """Every task in this process, in order; an exception propagates (no retry)."""

    name = "local"

    def resolve_device(self, device: str | None) -> str:
        return pick_device(device)

    def run(self, tasks: Sequence[Task], log: Callable[[str], None] = print) -> Iterator[Outcome]:
        for task in tasks:
            yield Outcome(task, value=task.fn(**task.kwargs, **task.local_kwargs))


def import_ray():
    """The ``ray`` module, or an :class:`ExecutorError` that says how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ExecutorError(
            f"--executor ray needs Ray, which is not installed ({exc}); install the extra: {RAY_INSTALL_HINT} "
            "(or pip install 'ray>=2.9'), on the driver and on every node of the cluster"
        ) from None
    return ray


class RayExecutor(Executor):
    """Each task is one Ray task asking for ``cpus_per_task`` CPUs and ``gpus_per_task`` GPUs.

    ``address``: ``None`` starts a local Ray instance for the run (stopped after it), ``"auto"`` or
    ``"HOST:6379"`` joins a running cluster. If Ray is already initialised in this process, that connection is used
    (and left open). ``retries`` extra attempts per failed task; ``threads`` torch threads per task (default: the
    task's CPUs). ``env_vars`` are set in every task's process (``OMP_WAIT_POLICY=PASSIVE`` unless given).
    """

    name = "ray"
    remote = True

    def __init__(
        self,
        address: str | None = None,
        *,
        cpus_per_task: float = 1,
        gpus_per_task: float = 0,
        threads: int | None = None,
        retries: int = 1,
        env_vars: Mapping[str, str] | None = None,
    ) -> None:
        if not cpus_per_task > 0:
            raise ExecutorError(f"--cpus-per-task must be > 0, got {cpus_per_task}")
        if gpus_per_task < 0:
            raise ExecutorError(f"--gpus-per-task must be >= 0, got {gpus_per_task}")
        if threads is not None and threads < 1:
            raise ExecutorError(f"--threads must be >= 1, got {threads}")
        self.ray = import_ray()
        self.address = address
        self.cpus_per_task = cpus_per_task
        self.gpus_per_task = gpus_per_task
        self.threads = threads if threads is not None else max(1, math.floor(cpus_per_task))
        self.retries = retries
        self.env_vars = {"OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY", "PASSIVE"), **dict(env_vars or {})}

    def resolve_device(self, device: str | None) -> str:
        # Checked against the request, not against this machine: the driver may have no GPU while the workers do.
        if device is None:
            return "cuda" if self.gpus_per_task > 0 else "cpu"
        if device not in ("cpu", "cuda"):
            raise ExecutorError(f"unknown device {device!r}; expected cpu or cuda")
        if device == "cuda" and self.gpus_per_task == 0:
            raise ExecutorError("--device cuda with --executor ray needs --gpus-per-task > 0 (e.g. 1)")
        if device == "cpu" and self.gpus_per_task > 0:
            raise ExecutorError(f"--device cpu would leave the {self.gpus_per_task} GPU(s) per task unused")
        return device

    def describe(self) -> str:
        where = self.address or "a local instance"
        return f"ray ({where}; {self.cpus_per_task:g} CPU, {self.gpus_per_task:g} GPU, {self.threads} threads per task)"

    def _connect(self) -> bool:
        """Initialise Ray unless it is; True if this call started the connection (so it shuts it down)."""
        ray = self.ray
        if ray.is_initialized():
            return False
        try:
            ray.init(address=self.address)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ExecutorError(
                f"cannot connect to Ray at {self.address!r}: {exc} (start a cluster with `ray start --head`, "
                "or leave --address out for a local instance)"
            ) from None
        return True

    def _check_feasible(self) -> None:
        """A task no node can hold would wait forever: refuse it up front."""
        nodes = [n.get("Resources", {}) for n in self.ray.nodes() if n.get("Alive")]
        fits = [r for r in nodes if r.get("CPU", 0) >= self.cpus_per_task and r.get("GPU", 0) >= self.gpus_per_task]
        if not fits:
            have = ", ".join(f"{r.get('CPU', 0):g} CPU/{r.get('GPU', 0):g} GPU" for r in nodes) or "none"
            raise ExecutorError(
                f"no node of the Ray cluster has {self.cpus_per_task:g} CPU(s) and {self.gpus_per_task:g} GPU(s) "
                f"for a task (nodes: {have}); lower --cpus-per-task / --gpus-per-task or add nodes"
            )

    def run(self, tasks: Sequence[Task], log: Callable[[str], None] = print) -> Iterator[Outcome]:
        if not tasks:
            return
        ray = self.ray
        started = self._connect()
        pending: dict[Any, tuple[int, int]] = {}  # object ref -> (task index, attempt)
        try:
            self._check_feasible()
            remotes: dict[Callable, Any] = {}
            options = {
                "num_cpus": self.cpus_per_task,
                "num_gpus": self.gpus_per_task,
                "max_retries": 0,  # retries are done here, for exceptions and dead workers alike
                **({"runtime_env": {"env_vars": self.env_vars}} if self.env_vars else {}),
            }

            def submit(i: int, attempt: int) -> None:
                task = tasks[i]
                if task.fn not in remotes:
                    remotes[task.fn] = ray.remote(task.fn)
                ref = remotes[task.fn].options(name=task.label, **options).remote(**task.kwargs)
                pending[ref] = (i, attempt)

            for i in range(len(tasks)):
                submit(i, 1)
            have = ray.cluster_resources()
            log(
                f"{len(tasks)} tasks submitted to Ray ({have.get('CPU', 0):g} CPUs, {have.get('GPU', 0):g} GPUs in "
                f"the cluster; {self.cpus_per_task:g} CPU, {self.gpus_per_task:g} GPU, {self.threads} threads per task)"
            )
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    i, attempt = pending.pop(ref)
                    try:
                        value = ray.get(ref)
                    except Exception as exc:  # the task raised, or its worker or node died
                        error, tb = _describe_error(exc)
                        if attempt <= self.retries:
                            log(f"{tasks[i].label}: failed ({error}); retrying (attempt {attempt + 1})")
                            submit(i, attempt + 1)
                            continue
                        yield Outcome(tasks[i], error=error, traceback=tb, attempts=attempt)
                    else:
                        yield Outcome(tasks[i], value=value, attempts=attempt)
        finally:
            for ref in pending:  # interrupted (Ctrl-C, or the caller stopped): nothing keeps running
                ray.cancel(ref, force=True)
            if started:
                ray.shutdown()


def _describe_error(exc: BaseException) -> tuple[str, str]:
    """``("Type: message", full text)`` of a failed Ray task, unwrapped to the task's own exception."""
    cause = getattr(exc, "cause", None) or exc
    text = str(exc) if cause is not exc else "".join(traceback.format_exception(exc))
    message = str(cause).strip().splitlines()
    return f"{type(cause).__name__}: {message[0] if message else ''}".rstrip(": "), text


def make_executor(
    name: str = "local",
    *,
    address: str | None = None,
    cpus_per_task: float | None = None,
    gpus_per_task: float | None = None,
    threads: int | None = None,
) -> Executor:
    """An executor by name (``local`` or ``ray``), with the CLI's options; ray-only options refused for local."""
    if name == "local":
        options = {"--address": address, "--cpus-per-task": cpus_per_task, "--gpus-per-task": gpus_per_task}
        given = [opt for opt, value in options.items() if value is not None]
        if given:
            raise ExecutorError(f"{', '.join(given)}: only with --executor ray")
        return LocalExecutor()
    if name == "ray":
        return RayExecutor(
            address,
            cpus_per_task=1 if cpus_per_task is None else cpus_per_task,
            gpus_per_task=0 if gpus_per_task is None else gpus_per_task,
            threads=threads,
        )
    raise ExecutorError(f"unknown executor {name!r}; expected one of {list(EXECUTORS)}")
