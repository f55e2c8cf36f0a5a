"""The worker's background compile (worker/celery_app.py, `_warm_up_compiled_code`) runs in
its own session, so a signal to the worker's group does not reach it: it must still end with
the worker. Found left compiling after `startlab up` had stopped (2026-12-25)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import psutil
import pytest

from tests.conftest import REPO

WORKER = r"""
import os, sys, time
import worker.celery_app as app
app._warm_up_compiled_code()
print(app._warmups[0].pid, flush=True)
sys.stdin.readline()  # the test's go: the warm-up is compiling
if sys.argv[1] == "shutdown":
    app._stop_reaper()
    time.sleep(30)
else:
    os._exit(0)  # as a worker killed outright
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler: no warm-up")
@pytest.mark.parametrize("how", ["killed", "shutdown"])
def test_the_warm_up_ends_with_its_worker(tmp_path, how):
    """...and so does the compiler it is running (a stand-in that takes long: found compiling
    a minute after `startlab up` had stopped)."""
    marker = f"{1000 + os.getpid() % 1000}.{5 if how == 'killed' else 7}"  # sleep's argument
    slow = tmp_path / "slowcc"
    # gcc itself for its version and the cache's probe, a long sleep for CasADi's sources
    slow.write_text(
        f'#!/bin/sh\ncase "$*" in *startlab_jit*) exec sleep {marker};; esac\nexec gcc "$@"\n'
    )
    slow.chmod(0o755)
    env = {
        **os.environ,
        "CC": str(slow),
        "STARTLAB_JIT": "1",
        "STARTLAB_JIT_WARMUP": "1",
        "STARTLAB_JIT_CACHE": str(tmp_path / "jit"),
        "DATA_DIR": str(tmp_path / "data"),
    }
    worker = subprocess.Popen(
        [sys.executable, "-c", WORKER, how],
        cwd=REPO,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        pid = int(worker.stdout.readline())
        warm_up = psutil.Process(pid)
        deadline = time.monotonic() + 120
        while not _compiling(marker):
            assert time.monotonic() < deadline, "the warm-up never started compiling"
            time.sleep(0.1)
        worker.stdin.write("go\n")
        worker.stdin.flush()
        if how == "killed":
            worker.wait(timeout=30)
        deadline = time.monotonic() + 20
        while warm_up.is_running() and warm_up.status() != psutil.STATUS_ZOMBIE:
            assert time.monotonic() < deadline, f"the warm-up outlived its worker ({how})"
            time.sleep(0.2)
        deadline = time.monotonic() + 5
        while _compiling(marker):
            assert time.monotonic() < deadline, f"the compiler outlived the warm-up ({how})"
            time.sleep(0.2)
    finally:
        worker.kill()
        worker.wait()
        for p in _compiling(marker):
            p.kill()


def _compiling(marker: str) -> list[psutil.Process]:
    """The live stand-in compilers of this test."""
    out = []
    for p in psutil.process_iter(["cmdline", "status"]):
        if p.info["cmdline"] == ["sleep", marker] and p.info["status"] != psutil.STATUS_ZOMBIE:
            out.append(p)
    return out
