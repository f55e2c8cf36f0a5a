"""Uploads are parsed in a child process (issue 18, item 4): the API's memory does not grow
with an upload, and the parse's errors, limits and concurrency are still the API's answers.

The files are goniometer/1 CSVs written by bench/bench_upload_memory.py, which also starts
the API as a deployment runs it for the memory test.
"""

from __future__ import annotations

import importlib.util
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import ModuleType

import psutil
import pytest

from backend.ingest import IngestError, read_recording
from tests.conftest import REPO, SHARED
from tests.test_recordings_api import make_trial, stored_files, upload

BENCH = REPO / "bench" / "bench_upload_memory.py"


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_upload_memory", BENCH)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def csv_file(bench: ModuleType, folder: Path, size_mb: float, label: str) -> Path:
    body = bench.goniometer_body(size_mb, seed=len(label))
    return bench.write_goniometer_csv(folder / f"{label}.csv", body, label)


def in_flight(settings) -> list[Path]:  # noqa: ANN001
    tmp = settings.files_dir / "tmp"
    return list(tmp.iterdir()) if tmp.exists() else []


def parse_children() -> list[psutil.Process]:
    """The parse processes of this (the API's) process: the forkserver's children."""
    found = []
    for p in psutil.Process().children(recursive=True):
        try:
            if any("forkserver" in part for part in p.cmdline()):
                found += p.children()
        except psutil.Error:
            continue
    return found


@pytest.mark.timeout(300)
def test_the_api_process_does_not_grow_with_an_upload(bench, tmp_path):
    """The API as deployed (`startlab serve`, embedded SQLite): a 64 MB upload is parsed
    while the API's resident memory stays within a quarter of the file's size (the code
    that parsed in the API grew it by ~4x the size and kept most of it)."""
    big = csv_file(bench, tmp_path, 64, "long-sprint")
    warm = csv_file(bench, tmp_path, 0.5, "warm")
    api = bench.Api(REPO, tmp_path / "data")
    try:
        api.start()
        auth = api.login()
        trial_id = api.trial(auth)
        assert bench.post_file(api.url, auth, trial_id, warm)[0] == 201  # parser started
        pid = api.proc.pid
        before = bench.settle(pid, 1.0)
        idle_children = bench.children_rss_mb(pid)  # the forkserver, waiting
        with bench.Sampler(pid) as seen:
            status, _ = bench.post_file(api.url, auth, trial_id, big)
        after = bench.vm_status(pid)["VmRSS"]
    finally:
        api.stop()
    assert status == 201
    size_mb = big.stat().st_size / 2**20
    growth = max(seen.api_peak, after) - before
    assert growth < 0.25 * size_mb, f"API grew {growth:.0f} MB for a {size_mb:.0f} MB upload"
    # the parse's memory was spent in a child, not nowhere
    assert seen.children_peak - idle_children > size_mb, (seen.children_peak, idle_children)


def test_an_unreadable_file_is_422_with_the_readers_fields_and_leaves_nothing(
    bench, client, coach, deployment, tmp_path
):
    lines = bench.goniometer_body(0.2).split(b"\n")
    lines[1234] = lines[1234].replace(b",", b",volts?,", 1).rsplit(b",", 1)[0]
    header = b"# startlab-schema: goniometer/1\n"
    data = header + b"\n".join(lines)
    with pytest.raises(IngestError) as raised:  # what the reader says, in this process
        read_recording(data, "gonio.csv")
    trial_id = make_trial(client, coach)
    before = stored_files(deployment)
    r = upload(client, coach, trial_id, "gonio.csv", data)
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["title"] == "File not readable"
    assert {k: body[k] for k in raised.value.to_dict()} == raised.value.to_dict()
    assert body["file"] == "gonio.csv" and body["column"] and body["row"] == 1234
    assert client.get(f"/api/trials/{trial_id}/recordings", headers=coach.headers).json() == []
    assert stored_files(deployment) == before and in_flight(deployment) == []


def test_a_parse_over_the_memory_limit_is_413_and_the_api_keeps_answering(
    bench, client, coach, deployment, monkeypatch, tmp_path
):
    path = csv_file(bench, tmp_path, 20, "memory")
    trial_id = make_trial(client, coach)
    before = stored_files(deployment)
    monkeypatch.setattr(deployment, "upload_parse_memory_mb", 64)
    r = upload(client, coach, trial_id, path.name, path.read_bytes())
    assert r.status_code == 413, r.text
    body = r.json()
    assert body["title"] == "Upload too large to parse" and body["file"] == path.name
    assert path.name in body["detail"] and "UPLOAD_PARSE_MEMORY_MB" in body["detail"]
    assert client.get("/api/athletes", headers=coach.headers).status_code == 200
    assert client.get(f"/api/trials/{trial_id}/recordings", headers=coach.headers).json() == []
    assert stored_files(deployment) == before and in_flight(deployment) == []
    assert parse_children() == []
    monkeypatch.setattr(deployment, "upload_parse_memory_mb", 4096)  # the default
    r = upload(client, coach, trial_id, path.name, path.read_bytes())
    assert r.status_code == 201, r.text  # it was the limit, not the file


def test_a_parse_past_the_time_limit_is_422_and_its_process_is_gone(
    bench, client, coach, deployment, monkeypatch, tmp_path
):
    path = csv_file(bench, tmp_path, 20, "slow")
    trial_id = make_trial(client, coach)
    before = stored_files(deployment)
    monkeypatch.setattr(deployment, "upload_parse_time_limit_s", 0.1)
    r = upload(client, coach, trial_id, path.name, path.read_bytes())
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["file"] == path.name and "UPLOAD_PARSE_TIME_LIMIT_S" in body["message"]
    assert parse_children() == []
    assert stored_files(deployment) == before and in_flight(deployment) == []


def test_concurrent_uploads_are_parsed_a_bounded_number_at_a_time(
    bench, client, coach, deployment, monkeypatch, tmp_path
):
    monkeypatch.setattr(deployment, "upload_parse_concurrency", 2)
    paths = [csv_file(bench, tmp_path, 8, f"start-{i}") for i in range(4)]
    trial_id = make_trial(client, coach)
    most, done = 0, threading.Event()

    def watch() -> None:
        nonlocal most
        while not done.is_set():
            most = max(most, len(parse_children()))
            time.sleep(0.01)

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        with ThreadPoolExecutor(4) as pool:
            answers = list(
                pool.map(lambda p: upload(client, coach, trial_id, p.name, p.read_bytes()), paths)
            )
    finally:
        done.set()
        watcher.join()
    assert [a.status_code for a in answers] == [201] * 4, [a.text[:200] for a in answers]
    rows = {a.json()["original_filename"]: a.json()["streams"][0]["n_samples"] for a in answers}
    expected = len(paths[0].read_bytes().splitlines()) - 4  # 3 metadata lines and the header
    assert rows == {p.name: expected for p in paths}
    assert 1 <= most <= 2, most
    assert in_flight(deployment) == []


def test_an_upload_waits_for_a_parse_slot_then_is_503(client, coach, deployment, monkeypatch):
    from backend.recordings.child import ParseLimits, _slot

    monkeypatch.setattr(deployment, "upload_parse_concurrency", 1)
    monkeypatch.setattr(deployment, "upload_parse_time_limit_s", 0.5)
    trial_id = make_trial(client, coach)
    data = b"# startlab-schema: ergometer_torque/1\ntime_s,crank_torque_Nm\n0,1\n0.005,2\n0.01,3\n"
    before = stored_files(deployment)
    with _slot("another upload", ParseLimits.from_settings(deployment)):  # the only slot
        r = upload(client, coach, trial_id, "torque.csv", data)
    assert r.status_code == 503, r.text
    assert r.headers["retry-after"] and "torque.csv" in r.json()["detail"]
    assert stored_files(deployment) == before and in_flight(deployment) == []
    assert upload(client, coach, trial_id, "torque.csv", data).status_code == 201


def test_a_parser_that_dies_is_the_memory_limit_under_one_and_a_422_without():
    """Under RLIMIT_AS Arrow aborts (SIGABRT) or a thread crashes (SIGSEGV) where Python
    would raise MemoryError; without a limit a death is the reader's crash on the file."""
    from backend.recordings.child import ParseLimits, ParseOverMemory, _died

    limited, unlimited = ParseLimits(2**30, 60.0, 2), ParseLimits(None, 60.0, 2)
    assert isinstance(_died("trial.c3d", -6, limited), ParseOverMemory)
    crash = _died("trial.c3d", -11, unlimited)
    assert isinstance(crash, IngestError) and crash.file == "trial.c3d"
    assert "SIGSEGV" in crash.message


VICON_C3D = SHARED / "data" / "real" / "ezc3d-testfiles" / "Vicon.c3d"


@pytest.mark.skipif(not VICON_C3D.is_file(), reason=f"{VICON_C3D} not found")
def test_a_parse_killed_at_its_time_limit_leaves_no_copy_of_the_upload(tmp_path, monkeypatch):
    """The C3D reader copies the upload to a temporary file for ezc3d; a child killed while
    ezc3d reads cannot remove it. The copy is in the parse's scratch folder, which the API
    removes, not in the system's /tmp. The child here is forked from this process (not the
    forkserver) so that ezc3d is the stand-in below, which notes where its file is and hangs."""
    import multiprocessing as mp

    from backend.ingest.readers import c3d
    from backend.recordings import child

    seen = tmp_path / "seen"

    def hanging_ezc3d(path: str):
        seen.write_text(path)
        time.sleep(600)

    monkeypatch.setattr(c3d.ezc3d, "c3d", hanging_ezc3d)
    monkeypatch.setattr(child, "_context", lambda: mp.get_context("fork"))
    files_tmp = tmp_path / "files" / "tmp"
    files_tmp.mkdir(parents=True)
    upload_path = files_tmp / "upload-c3d"
    upload_path.write_bytes(VICON_C3D.read_bytes())
    staging = files_tmp / "upload-c3d.streams"
    staging.mkdir()
    parse = child.ChildParser(child.ParseLimits(None, 3.0, 1))
    with pytest.raises(IngestError, match="UPLOAD_PARSE_TIME_LIMIT_S"):
        parse(upload_path, "Vicon.c3d", None, 10**9, staging)
    copy = Path(seen.read_text())
    assert copy.parent == child.scratch_dir(staging)  # not the system's /tmp
    assert not copy.exists() and not copy.parent.exists()
    assert sorted(p.name for p in files_tmp.iterdir()) == ["upload-c3d", "upload-c3d.streams"]
