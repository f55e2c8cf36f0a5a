"""A solve in a child process: cancelled within seconds whatever it is doing, under a memory
limit, and its death reported in words (worker/jobs/isolate.py)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from worker.jobs.handlers import Cancelled
from worker.jobs.isolate import SolveFailed, run_isolated


def _vm_size() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmSize")


def test_a_cancel_stops_a_solve_that_never_reports(tmp_path):
    """Building an NLP or compiling reports nothing for minutes (and holds the GIL): the
    solve is asked to stop, then killed after the grace period."""

    def build_forever(raw, progress, out_dir):  # noqa: ANN001, ANN202
        import sys

        sys.setswitchinterval(30.0)
        while True:
            pass

    asked = time.monotonic() + 0.5
    t0 = time.monotonic()
    with pytest.raises(Cancelled):
        run_isolated(
            build_forever,
            {},
            tmp_path,
            lambda data: None,
            lambda: Cancelled("cancelled by request") if time.monotonic() > asked else None,
            None,
            grace_s=1.0,
        )
    assert time.monotonic() - t0 < 10


def test_a_cancel_between_reports_stops_at_the_next_one(tmp_path):
    reports = []

    def iterate(raw, progress, out_dir):  # noqa: ANN001, ANN202
        for k in range(10_000):
            progress({"iteration": k})
            time.sleep(0.01)
        return {"finished": True}

    def on_progress(data):  # noqa: ANN001, ANN202
        reports.append(data["iteration"])
        if len(reports) == 5:
            raise Cancelled("cancelled by request")

    with pytest.raises(Cancelled):
        run_isolated(iterate, {}, tmp_path, on_progress, lambda: None, None)
    assert reports[:5] == [0, 1, 2, 3, 4] and len(reports) == 5


def test_a_solve_over_its_memory_limit_fails_with_the_reason(tmp_path):
    def grow(raw, progress, out_dir):  # noqa: ANN001, ANN202
        return {"n": len(bytearray(3 * 2**30))}

    limit = _vm_size() + 512 * 2**20
    with pytest.raises(SolveFailed, match="out of memory.*limit"):
        run_isolated(grow, {}, tmp_path, lambda d: None, lambda: None, limit)


def test_a_solver_process_that_dies_is_reported_not_waited_for(tmp_path):
    def crash(raw, progress, out_dir):  # noqa: ANN001, ANN202
        os.kill(os.getpid(), signal.SIGKILL)  # as the kernel does to a process out of memory

    with pytest.raises(SolveFailed, match="signal 9"):
        run_isolated(crash, {}, tmp_path, lambda d: None, lambda: None, None)


def test_the_summary_and_the_progress_come_back(tmp_path):
    seen = []

    def solve(raw, progress, out_dir):  # noqa: ANN001, ANN202
        progress({"percent": 50})
        (out_dir / "x.txt").write_text("kept")
        return {"objective": raw["x"] * 2}

    assert run_isolated(solve, {"x": 21}, tmp_path, seen.append, lambda: None, None) == {
        "objective": 42
    }
    assert seen == [{"percent": 50}] and (tmp_path / "x.txt").read_text() == "kept"
