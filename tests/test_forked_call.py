"""worker.proc.ForkedCall, which runs the second start of a solve on the other core."""

from __future__ import annotations

import os
import time

import pytest

from worker.proc import ForkedCall, pid_alive


def test_the_child_returns_its_value_to_the_parent():
    call = ForkedCall(lambda: {"pid": os.getpid(), "x": [1.5, 2.5]})
    assert call.wait(30)
    out = call.result()
    assert out["x"] == [1.5, 2.5] and out["pid"] != os.getpid()


def test_a_failure_in_the_child_is_raised_with_its_reason():
    call = ForkedCall(lambda: 1 / 0)
    with pytest.raises(RuntimeError, match="ZeroDivisionError"):
        call.result()


def test_a_child_over_its_time_is_stopped():
    call = ForkedCall(lambda: time.sleep(60))
    t = time.perf_counter()
    assert not call.wait(0.3)
    call.kill()
    assert time.perf_counter() - t < 5
    assert not pid_alive(call.pid)
    with pytest.raises(RuntimeError, match="stopped"):
        call.result()
