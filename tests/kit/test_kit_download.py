"""``bimanual-bench download`` against a local HTTP server started by the test (127.0.0.1 only): a full download
and unpack, an interrupted transfer resumed with ``Range``, corrupted archives refused with nothing unpacked, a
second run that downloads nothing, and clear errors for no network, HTTP errors and a full disk."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import socket
import threading
import zipfile
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from builders import tiny_dataset

from bimanual_bench import cache, kit, sim
from bimanual_bench.cli import main
from bimanual_bench.data import load_dataset
from bimanual_bench.kit import download as dl

PARTS = ("3d_objects", "spatial_relations", "ground_truth")


class ArchiveServer:
    """Serves ``files`` (name -> bytes) with Range support; can cut transfers short or serve corrupted bytes."""

    def __init__(self) -> None:
        self.files: dict[str, bytes] = {}
        self.cut: dict[str, list[int]] = {}  # name -> bytes to send, one entry per request to cut
        self.corrupt: set[str] = set()
        self.status: dict[str, int] = {}
        self.log: list[tuple[str, str | None]] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # quiet
                pass

            def do_GET(self):
                name = self.path.rsplit("/", 1)[-1]
                rng = self.headers.get("Range")
                server.log.append((name, rng))
                if name in server.status:
                    self.send_error(server.status[name])
                    return
                if name not in server.files:
                    self.send_error(404)
                    return
                data = server.files[name]
                if name in server.corrupt:
                    data = bytearray(data)
                    for i in range(len(data) // 3, len(data) // 3 + 64):
                        data[i] ^= 0x5A
                    data = bytes(data)
                start = 0
                if rng and rng.startswith("bytes=") and rng.endswith("-"):
                    start = int(rng[6:-1])
                    if start >= len(data):
                        self.send_response(416)
                        self.send_header("Content-Range", f"bytes */{len(data)}")
                        self.send_header("Content-Length", "0")
                        self.end_headers()
                        return
                    self.send_response(206)
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
                else:
                    self.send_response(200)
                body = data[start:]
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Content-Type", "application/zip")
                self.end_headers()
                cuts = server.cut.get(name)
                if cuts:
                    self.wfile.write(body[: cuts.pop(0)])
                    self.wfile.flush()
                    self.close_connection = True
                    return
                self.wfile.write(body)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/download/"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def requests(self, name: str | None = None) -> list[tuple[str, str | None]]:
        return [r for r in self.log if name is None or r[0] == name]

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def _zip(source: Path, folder: str, arc_top: str, member_filter) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        base = source / folder
        for path in sorted(base.rglob("*")):
            rel = path.relative_to(base)
            if path.is_file() and member_filter(rel):
                z.write(path, f"{arc_top}/{rel.as_posix()}")
    return buf.getvalue()


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A simulated KIT tree (tiny recordings of subjects 1-2) and its three archives, as the site would serve them."""
    root = tmp_path_factory.mktemp("source")
    recordings = []
    for rec in tiny_dataset(subjects=(1, 2), takes=(0, 7), tasks=("task_1_k_cooking",)).recordings:
        labels = rec.labels.copy()
        labels[:, -1] = labels[:, -2]  # the key-frame format cannot end on a one-frame segment
        recordings.append(dataclasses.replace(rec, labels=labels, label_keyframes=None, metadata={}))
    sim.write_kit_tree(root, recordings)
    archives = {
        # one archive keeps the store folder, the other has its own top-level folder: both merge into one store
        "bimacs_derived_data_3d_objects.zip": _zip(
            root, kit.DERIVED_DIR, kit.DERIVED_DIR, lambda rel: "3d_objects" in rel.parts
        ),
        "bimacs_derived_data_spatial_relations.zip": _zip(
            root, kit.DERIVED_DIR, "bimacs_derived_data_spatial_relations", lambda rel: "spatial_relations" in rel.parts
        ),
        "bimacs_rgbd_data_ground_truth.zip": _zip(root, kit.GROUND_TRUTH_DIR, kit.GROUND_TRUTH_DIR, lambda rel: True),
    }
    return root, archives, [r.key for r in recordings]


@pytest.fixture
def server(source):
    s = ArchiveServer()
    s.files.update(source[1])
    yield s
    s.close()


def _files(root: Path, store: str) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted((root / store).rglob("*")) if p.is_file()}


def _assert_tree_matches(root: Path, source: Path) -> None:
    for store in (kit.DERIVED_DIR, kit.GROUND_TRUTH_DIR):
        assert _files(root, store) == _files(source, store), store


def test_archive_names_follow_the_site():
    assert [dl.archive_name(p) for p in dl.PARTS] == [
        "bimacs_derived_data_2d_objects.zip",
        "bimacs_derived_data_3d_objects.zip",
        "bimacs_derived_data_spatial_relations.zip",
        "bimacs_derived_data_body_pose.zip",
        "bimacs_derived_data_hand_pose.zip",
        "bimacs_rgbd_data_ground_truth.zip",
    ]
    assert dl.DEFAULT_BASE_URL == "https://bimanual-actions.humanoids.kit.edu/download/"
    assert dl.parse_parts(None) == PARTS
    assert dl.parse_parts("ground_truth, 3d_objects,ground_truth") == ("ground_truth", "3d_objects")
    with pytest.raises(dl.DownloadError, match="unknown modality 'rgb'"):
        dl.parse_parts("3d_objects,rgb")


def test_full_download_unpack_and_load(server, source, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    root = tmp_path / "kit"
    report = dl.download(root, base_url=server.url, progress=True)
    err = capsys.readouterr().err
    for name in server.files:  # one progress bar per archive
        assert name in err
    assert [a.action for a in report.archives] == ["downloaded"] * 3
    _assert_tree_matches(root, source[0])
    assert not (root / dl.DOWNLOAD_DIR).exists(), "archives or partial files left behind"
    assert not any(p.name.startswith(".") for p in root.iterdir())
    state = json.loads((root / dl.STATE_FILE).read_text())
    for name, data in server.files.items():
        entry = state["archives"][name]
        assert entry["sha256"] == hashlib.sha256(data).hexdigest() and entry["bytes"] == len(data)
        assert entry["unpacked"] and not entry["pinned"]
    assert "recorded (no pinned value configured)" in report.summary()
    # the downloaded tree loads (no RGB-D store, so the frame rates are inferred, and it says so)
    with pytest.warns(UserWarning, match="have no metadata.csv"):
        dataset = load_dataset("bimacs-v1", root=root, progress=False)
    assert sorted(dataset.keys) == sorted(source[2])
    assert all(r.fps == 30.0 for r in dataset if r.key.startswith("subject_2/"))


def test_second_run_is_a_no_op(server, source, tmp_path):
    root = tmp_path / "kit"
    dl.download(root, base_url=server.url, progress=False)
    first = len(server.log)
    assert first == 3
    before = {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}
    report = dl.download(root, base_url=server.url, progress=False)
    assert len(server.log) == first, "a second run made requests"
    assert [a.action for a in report.archives] == ["skipped"] * 3 and not report.downloaded
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()} == before
    assert "already downloaded and unpacked" in report.summary()
    # pinning the hash that was seen changes nothing either
    pins = {n: hashlib.sha256(d).hexdigest() for n, d in server.files.items()}
    dl.download(root, base_url=server.url, sha256=pins, progress=False)
    assert len(server.log) == first


def test_interrupted_transfer_resumes_within_a_run(server, source, tmp_path):
    name = "bimacs_derived_data_3d_objects.zip"
    size = len(server.files[name])
    server.cut[name] = [size // 3, size // 3]  # cut twice: a third, then another third
    root = tmp_path / "kit"
    report = dl.download(root, ["3d_objects"], base_url=server.url, progress=False, sleep=lambda s: None)
    assert server.requests(name) == [
        (name, None),
        (name, f"bytes={size // 3}-"),
        (name, f"bytes={2 * (size // 3)}-"),
    ]
    assert report.archives[0].requests == 3
    assert _files(root, kit.DERIVED_DIR) == {
        k: v for k, v in _files(source[0], kit.DERIVED_DIR).items() if "/3d_objects/" in k
    }


def test_interrupted_transfer_resumes_on_the_next_run(server, source, tmp_path):
    name = "bimacs_rgbd_data_ground_truth.zip"
    size = len(server.files[name])
    server.cut[name] = [size // 2]
    root = tmp_path / "kit"
    with pytest.raises(dl.DownloadError, match="cut short.*run the same command again to resume"):
        dl.download(root, ["ground_truth"], base_url=server.url, retries=0, progress=False)
    part = root / dl.DOWNLOAD_DIR / (name + ".part")
    assert part.stat().st_size == size // 2
    assert not (root / dl.DOWNLOAD_DIR / name).exists(), "an incomplete file got its final name"
    assert not (root / kit.GROUND_TRUTH_DIR).exists()
    report = dl.download(root, ["ground_truth"], base_url=server.url, progress=False)
    assert server.requests(name)[-1] == (name, f"bytes={size // 2}-")
    assert report.archives[0].action == "resumed"
    assert report.archives[0].sha256 == hashlib.sha256(server.files[name]).hexdigest()
    assert _files(root, kit.GROUND_TRUTH_DIR) == _files(source[0], kit.GROUND_TRUTH_DIR)
    # a .part that already holds the whole file is finished without a body (the server answers 416)
    root2 = tmp_path / "kit2"
    (root2 / dl.DOWNLOAD_DIR).mkdir(parents=True)
    (root2 / dl.DOWNLOAD_DIR / (name + ".part")).write_bytes(server.files[name])
    dl.download(root2, ["ground_truth"], base_url=server.url, progress=False)
    assert _files(root2, kit.GROUND_TRUTH_DIR) == _files(source[0], kit.GROUND_TRUTH_DIR)


def _nothing_unpacked(root: Path) -> None:
    assert not (root / kit.DERIVED_DIR).exists()
    assert not dl.read_state(root)["archives"]
    leftovers = [p for p in root.rglob("*") if p.is_file()]
    assert leftovers == [], leftovers


def test_corrupted_archive_with_a_pinned_hash_is_refused(server, tmp_path):
    name = "bimacs_derived_data_3d_objects.zip"
    good = hashlib.sha256(server.files[name]).hexdigest()
    server.corrupt.add(name)
    root = tmp_path / "kit"
    with pytest.raises(dl.ChecksumError, match=f"SHA-256 mismatch: got [0-9a-f]{{64}}, expected {good} \\(pinned\\)"):
        dl.download(root, ["3d_objects"], base_url=server.url, sha256={"3d_objects": good}, progress=False)
    _nothing_unpacked(root)
    server.corrupt.clear()  # the mirror is fixed: the next run downloads afresh and succeeds
    report = dl.download(root, ["3d_objects"], base_url=server.url, sha256={name: good}, progress=False)
    assert report.archives[0].pinned and "matches the pinned value" in report.summary()


def test_corrupted_archive_without_a_pin_is_refused_by_its_crc(server, tmp_path):
    server.corrupt.add("bimacs_derived_data_3d_objects.zip")
    root = tmp_path / "kit"
    with pytest.raises(dl.ChecksumError, match="refused, nothing unpacked"):
        dl.download(root, ["3d_objects"], base_url=server.url, progress=False)
    _nothing_unpacked(root)


def test_a_changed_archive_is_refused_against_the_recorded_hash(server, tmp_path):
    name = "bimacs_rgbd_data_ground_truth.zip"
    root = tmp_path / "kit"
    dl.download(root, ["ground_truth"], base_url=server.url, progress=False, keep_archives=True)
    recorded = dl.read_state(root)["archives"][name]["sha256"]
    state = dl.read_state(root)
    state["archives"][name]["unpacked"] = False  # as if unpacking had been interrupted
    (root / dl.STATE_FILE).write_text(json.dumps(state))
    (root / dl.DOWNLOAD_DIR / name).write_bytes(b"PK\x03\x04 not the archive")
    with pytest.raises(dl.ChecksumError, match=f"expected {recorded} \\(recorded in bimacs_download.json"):
        dl.download(root, ["ground_truth"], base_url=server.url, progress=False)
    assert not (root / dl.DOWNLOAD_DIR / name).exists()


def test_unsafe_member_paths_are_refused(server, tmp_path):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("../escape.txt", "x")
    server.files["bimacs_rgbd_data_ground_truth.zip"] = buf.getvalue()
    root = tmp_path / "kit"
    with pytest.raises(dl.ChecksumError, match="unsafe member path"):
        dl.download(root, ["ground_truth"], base_url=server.url, progress=False)
    assert not (tmp_path / "escape.txt").exists()


def test_no_network(tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there
    with pytest.raises(dl.DownloadError, match=f"cannot reach http://127.0.0.1:{port}/.*check the network connection"):
        dl.download(tmp_path / "kit", ["ground_truth"], base_url=f"http://127.0.0.1:{port}", progress=False)


def test_http_errors(server, tmp_path):
    server.files.pop("bimacs_derived_data_3d_objects.zip")
    with pytest.raises(dl.DownloadError, match="HTTP error 404 .*bimacs_derived_data_3d_objects.zip.*--base-url"):
        dl.download(tmp_path / "kit", ["3d_objects"], base_url=server.url, progress=False)
    server.status["bimacs_rgbd_data_ground_truth.zip"] = 503
    with pytest.raises(dl.DownloadError, match="HTTP error 503"):
        dl.download(tmp_path / "kit", ["ground_truth"], base_url=server.url, progress=False)


def test_full_disk(server, tmp_path, monkeypatch):
    real = dl.shutil.disk_usage

    def tiny(path):
        usage = real(path)
        return usage._replace(free=1000)

    monkeypatch.setattr(dl.shutil, "disk_usage", tiny)
    root = tmp_path / "kit"
    with pytest.raises(dl.DownloadError, match=r"disk full writing .*needed, 0.0 MB free; free some space"):
        dl.download(root, ["3d_objects"], base_url=server.url, progress=False)
    assert not (root / kit.DERIVED_DIR).exists()


def test_enospc_while_writing_is_reported(server, tmp_path, monkeypatch):
    import builtins

    real_open = builtins.open

    class FullFile:
        def __init__(self, f):
            self.f = f

        def write(self, block):
            raise OSError(28, os.strerror(28))

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

    def fake_open(file, mode="r", *args, **kwargs):
        f = real_open(file, mode, *args, **kwargs)
        return FullFile(f) if str(file).endswith(".part") else f

    monkeypatch.setattr(builtins, "open", fake_open)
    with pytest.raises(dl.DownloadError, match="disk full writing .*partial download is kept and resumes"):
        dl.download(tmp_path / "kit", ["ground_truth"], base_url=server.url, progress=False)


def test_download_command_line(server, source, tmp_path, capsys):
    root = tmp_path / "kit"
    args = ["download", "--root", str(root), "--base-url", server.url, "--quiet"]
    assert main([*args, "--modalities", "3d_objects,spatial_relations,ground_truth"]) == 0
    out = capsys.readouterr().out
    assert "bimacs_derived_data_3d_objects.zip: downloaded" in out and "next: bimanual-bench prepare" in out
    _assert_tree_matches(root, source[0])
    assert main(args) == 0
    assert "nothing to do" in capsys.readouterr().out
    assert main([*args, "--modalities", "rgb"]) == 1
    assert "unknown modality 'rgb'" in capsys.readouterr().err
    assert main([*args, "--sha256", "3d_objects=abc"]) == 1
    assert "64-digit hex" in capsys.readouterr().err


def _zip_members(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def test_a_zip_bomb_is_refused_from_its_directory_before_extracting(server, tmp_path, monkeypatch, capsys):
    name = "bimacs_rgbd_data_ground_truth.zip"
    bomb = _zip_members({f"{kit.GROUND_TRUTH_DIR}/subject_1/task_1_k_cooking/take_0.json": b"0" * 5_000_000})
    assert len(bomb) * dl.MAX_UNPACK_RATIO < 5_000_000
    server.files[name] = bomb

    def no_decompressing(*args, **kwargs):
        raise AssertionError("the archive was decompressed before its sizes were checked")

    root = tmp_path / "kit"
    with monkeypatch.context() as m:
        m.setattr(zipfile.ZipFile, "testzip", no_decompressing)
        m.setattr(zipfile.ZipFile, "extractall", no_decompressing)
        with pytest.raises(dl.ChecksumError, match=f"{name}: its members unpack to 5.0 MB, over 100x the archive's"):
            dl.download(root, ["ground_truth"], base_url=server.url, progress=False)
    assert not (root / kit.GROUND_TRUTH_DIR).exists() and not dl.read_state(root)["archives"]
    assert [p for p in root.rglob("*") if p.is_file()] == [], "the refused archive was kept"
    args = ["download", "--root", str(root), "--base-url", server.url, "--quiet", "--modalities", "ground_truth"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert err.startswith("bimanual-bench: error: ") and name in err and "zip bomb" in err and "--sha256" in err
    # a pinned hash vouches for the archive: the bound is for archives nobody vouched for
    report = dl.download(
        root, ["ground_truth"], base_url=server.url, sha256={name: hashlib.sha256(bomb).hexdigest()}, progress=False
    )
    assert report.archives[0].files == 1


def test_an_archive_file_named_like_a_store_folder_is_refused(server, source, tmp_path, capsys):
    name = "bimacs_derived_data_3d_objects.zip"
    good = server.files[name]
    root = tmp_path / "kit"
    for member in (kit.DERIVED_DIR, "bimacs_derived_data_3d_objects", "subject_1", dl.STATE_FILE):
        server.files[name] = _zip_members({member: b"not a folder"})
        with pytest.raises(dl.ChecksumError, match=f"{name}: member '{member}' .*refused, nothing unpacked"):
            dl.download(root, ["3d_objects"], base_url=server.url, progress=False)
        assert not (root / kit.DERIVED_DIR).exists() and not (root / dl.STATE_FILE).exists()
    server.files[name] = good  # the next download goes through
    report = dl.download(root, ["3d_objects"], base_url=server.url, progress=False)
    assert report.archives[0].files == len(_files(source[0], kit.DERIVED_DIR)) // 2


def test_a_file_where_the_store_folder_goes_is_a_clear_error(server, source, tmp_path, capsys):
    root = tmp_path / "kit"
    root.mkdir()
    (root / kit.DERIVED_DIR).write_text("left here by hand")
    args = ["download", "--root", str(root), "--base-url", server.url, "--quiet", "--modalities", "3d_objects"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert err.startswith("bimanual-bench: error: ") and "Traceback" not in err
    assert f"cannot unpack into {root / kit.DERIVED_DIR}: a file stands where a folder goes" in err
    (root / kit.DERIVED_DIR).unlink()
    before = len(server.log)
    assert main(args) == 0
    assert len(server.log) == before, "the archive kept after the error was downloaded again"
    assert (root / kit.DERIVED_DIR).is_dir()
