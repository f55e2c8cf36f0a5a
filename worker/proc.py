"""Process helpers shared by the supervisor (`startlab up`) and the solver's JIT cache; no
third-party imports (the API process imports this too)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import pickle
import select
import signal
from collections.abc import Callable

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Ask the kernel to send `sig` to this process when its parent (thread) ends; for a
    child between fork and exec, or a forked child itself. Linux only (else nothing)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, sig)


def pid_alive(pid: int) -> bool:
    """True if a process with this pid exists (also when it belongs to another user)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class ForkedCall:
    """`fn()` in a forked child, its return value (pickled) read back by `result`.

    The child stays in its parent's process group (a job's cancel, which kills the group,
    ends it too) and dies with its parent (PR_SET_PDEATHSIG). Linux only; used for the
    second start of a solve on the second core (worker/ocp/mesh.py)."""

    def __init__(self, fn: Callable[[], object]) -> None:
        read, write = os.pipe()
        self.pid = os.fork()
        if self.pid == 0:  # the child: never returns
            os.close(read)
            try:
                die_with_parent(signal.SIGKILL)
                data = pickle.dumps(("ok", fn()))
            except BaseException as exc:  # noqa: BLE001 - reported to the parent
                data = pickle.dumps(("error", f"{type(exc).__name__}: {exc}"))
            with os.fdopen(write, "wb") as fh:
                fh.write(data)
            os._exit(0)
        os.close(write)
        self._read: int | None = read

    def wait(self, timeout_s: float) -> bool:
        """True once the child's result can be read (it wrote it or ended), within timeout_s."""
        if self._read is None:
            return True
        ready, _, _ = select.select([self._read], [], [], max(timeout_s, 0.0))
        return bool(ready)

    def result(self) -> object:
        """Wait for the child; its return value, or RuntimeError with its failure."""
        if self._read is None:
            raise RuntimeError("the forked call was stopped")
        with os.fdopen(self._read, "rb") as fh:
            data = fh.read()
        self._read = None
        os.waitpid(self.pid, 0)
        if not data:
            raise RuntimeError("the forked call ended without a result")
        status, value = pickle.loads(data)
        if status != "ok":
            raise RuntimeError(value)
        return value

    def kill(self) -> None:
        if self._read is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, signal.SIGKILL)
        os.close(self._read)
        self._read = None
        with contextlib.suppress(ChildProcessError):
            os.waitpid(self.pid, 0)
