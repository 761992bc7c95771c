"""Early stopping on a validation loss, shared by the trainers (:mod:`baselines.graph_network.training`, stage 2 of
:mod:`baselines.long_context.training`).

A trainer runs its own iterations and calls :meth:`EarlyStopping.step` after each (its mean loss and sample count),
then :meth:`EarlyStopping.check` with the validation loss when a check is due (every ``eval_every`` iterations and
at the last). The helper keeps the best state (a copy of the model's ``state_dict`` at the lowest validation loss;
the initial state until a check improves on it), the history of the checks (iteration, mean training loss since the
previous check, validation loss), the progress bar, and the stopping rule: training stops after ``patience``
consecutive checks without a new minimum — *stopped by the rule* — or at ``max_iterations`` — *stopped by the cap*
(:func:`stopped_by`). :meth:`EarlyStopping.finish` loads the best state into the model.
"""

from __future__ import annotations

import copy
import math
import sys
import time

import torch
from tqdm.auto import tqdm


def stopped_by(stopped_early: bool) -> str:
    """How a training run ended, as recorded in ``run.json`` and the reports: ``"rule"`` or ``"cap"``."""
    return "rule" if stopped_early else "cap"


class EarlyStopping:
    """The best state, the patience rule, the history of checks and the progress bar of one training run.

    ``tags`` lead every history entry (e.g. ``{"stage": "sequence"}``); ``throughput`` adds ``samples_per_s`` (the
    samples since the previous check over the wall time since then, the check's included) to every entry and the
    bar; ``postfix_every``: also refresh the bar's figures every that many iterations between checks.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        *,
        patience: int,
        max_iterations: int,
        eval_every: int,
        progress: bool = True,
        desc: str = "train",
        tags: dict | None = None,
        throughput: bool = False,
        postfix_every: int | None = None,
    ) -> None:
        self.model, self.patience, self.max_iterations, self.eval_every = model, patience, max_iterations, eval_every
        self.tags, self.throughput, self.postfix_every = dict(tags or {}), throughput, postfix_every
        self.best_state = copy.deepcopy(model.state_dict())
        self.best_loss, self.best_iteration = math.inf, 0
        self.iteration, self.samples_seen = 0, 0
        self.checks_without_gain, self.stopped_early = 0, False
        self.history: list[dict] = []
        self._window_loss, self._window_n, self._window_t = 0.0, 0, time.perf_counter()
        self.progress, self.desc = progress, desc
        self._bar = tqdm(total=max_iterations, desc=desc, unit="it", disable=not progress, leave=False)

    @property
    def done(self) -> bool:
        """Whether training is over: stopped by the rule, or at the iteration cap."""
        return self.stopped_early or self.iteration >= self.max_iterations

    @property
    def stopped_by(self) -> str:
        return stopped_by(self.stopped_early)

    def start(self, val_loss: float) -> None:
        """A check before the first iteration (its state is the best so far; its entry's training loss is NaN)."""
        self.best_loss, self.best_iteration = val_loss, self.iteration
        self.best_state = copy.deepcopy(self.model.state_dict())
        self.history.append({**self.tags, "iteration": self.iteration, "loss": math.nan, "val_loss": val_loss})

    def step(self, loss: float, samples: int) -> bool:
        """Count one iteration (``loss``: its mean over ``samples``); True when a validation check is due."""
        self.iteration += 1
        self.samples_seen += samples
        self._window_loss += loss * samples
        self._window_n += samples
        self._bar.update(1)
        due = self.iteration % self.eval_every == 0 or self.iteration == self.max_iterations
        if not due and self.postfix_every and self.iteration % self.postfix_every == 0 and self._window_n:
            last = "-" if not self.history else f"{self.history[-1]['val_loss']:.3f}"
            self._bar.set_postfix(loss=f"{self._window_loss / self._window_n:.3f}", val=last, **self._rate())
        return due

    def _rate(self) -> dict:
        if not self.throughput:
            return {}
        return {"sps": f"{self._window_n / (time.perf_counter() - self._window_t):.0f}"}

    def check(self, val_loss: float) -> bool:
        """Record a validation check; keeps the state if it is a new minimum. True when the rule stops training."""
        loss = self._window_loss / self._window_n
        entry = {**self.tags, "iteration": self.iteration, "loss": loss, "val_loss": val_loss}
        postfix = {"loss": f"{loss:.3f}", "val": f"{val_loss:.3f}"}
        if self.throughput:
            rate = self._window_n / (time.perf_counter() - self._window_t)
            entry["samples_per_s"] = rate
            postfix["sps"] = f"{rate:.0f}"
        self.history.append(entry)
        self._bar.set_postfix(**postfix)
        self._window_loss, self._window_n, self._window_t = 0.0, 0, time.perf_counter()
        if val_loss < self.best_loss:
            self.best_loss, self.best_iteration, self.checks_without_gain = val_loss, self.iteration, 0
            self.best_state = copy.deepcopy(self.model.state_dict())
        else:
            self.checks_without_gain += 1
            if self.checks_without_gain >= self.patience:
                self.stopped_early = True
        return self.stopped_early

    @property
    def reason(self) -> str:
        """Why training ended (or that it has not), in words: the bar counts to the cap, so a stop by the rule
        before it needs saying."""
        if self.stopped_early:
            return (
                f"stopped early at iteration {self.iteration} of at most {self.max_iterations}: no new best "
                f"validation loss in {self.patience} checks (every {self.eval_every} iterations); best "
                f"{self.best_loss:.3f} at iteration {self.best_iteration}"
            )
        if self.iteration >= self.max_iterations:
            return (
                f"stopped at the cap of {self.max_iterations} iterations; best validation loss "
                f"{self.best_loss:.3f} at iteration {self.best_iteration}"
            )
        return f"running: iteration {self.iteration} of at most {self.max_iterations}"

    def finish(self) -> None:
        """Close the bar, say why training stopped (with ``progress``) and load the best state into the model (in
        eval mode)."""
        self._bar.close()
        if self.progress:
            print(f"{self.desc}: {self.reason}", file=sys.stderr)
        self.model.load_state_dict(self.best_state)
        self.model.eval()
