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
if sys.argv[1] == "shutdown":
    app._stop_reaper()
    time.sleep(30)
else:
    os._exit(0)  # as a worker killed outright
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler: no warm-up")
@pytest.mark.parametrize("how", ["killed", "shutdown"])
def test_the_warm_up_ends_with_its_worker(tmp_path, how):
    env = {
        **os.environ,
        "STARTLAB_JIT": "1",
        "STARTLAB_JIT_WARMUP": "1",
        "STARTLAB_JIT_CACHE": str(tmp_path / "jit"),
        "DATA_DIR": str(tmp_path / "data"),
    }
    worker = subprocess.Popen(
        [sys.executable, "-c", WORKER, how], cwd=REPO, env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        pid = int(worker.stdout.readline())
        warm_up = psutil.Process(pid)
        if how == "killed":
            worker.wait(timeout=30)
        deadline = time.monotonic() + 20
        while warm_up.is_running() and warm_up.status() != psutil.STATUS_ZOMBIE:
            assert time.monotonic() < deadline, f"the warm-up outlived its worker ({how})"
            time.sleep(0.2)
    finally:
        worker.kill()
        worker.wait()
