"""One child process per solve (issue 18, item 2).

The pool process that took a job only watches: it renews the lease, writes progress and
notices a cancel, while a forked child runs the handler. So

- the lease is renewed through every phase, also while CasADi builds or gcc compiles (that
  C++ work holds the GIL, which starved a heartbeat thread in the same process: a second
  worker was sent the job while the first still ran it);
- a cancel is honoured within seconds whatever the solve is doing: the child is asked to stop
  at its next progress report and, if it has not after `grace_s`, its process group (gcc
  included) is killed;
- the child runs under a memory limit (RLIMIT_AS): a solve that outgrows it fails with that
  reason, and neither the pool process nor the worker goes down with it.

The child talks to the parent over a pipe: ("progress", dict), then ("done", summary) or
("error", kind, message). It never touches the database.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import resource
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from worker.jobs.handlers import Cancelled

PR_SET_PDEATHSIG = 1
POLL_S = 0.2


class SolveFailed(Exception):
    """The child's failure, already in words (its exception's type and message)."""


class WorkerStopping(Exception):
    """This worker is being stopped: the job is left for the next one (runner.STOPPING)."""


def _child(handler, raw: dict, out_dir: Path, conn, memory_limit_bytes: int | None) -> None:  # noqa: ANN001
    os.setpgrp()  # its own group: a kill reaches the compiler it started too
    with contextlib.suppress(OSError):  # die with the watching parent, whatever kills it
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, signal.SIG_DFL)
    if memory_limit_bytes:
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit_bytes, memory_limit_bytes))

    def progress(data: dict[str, Any]) -> None:
        conn.send(("progress", data))
        if conn.poll() and conn.recv() == "stop":
            raise Cancelled("cancelled by request")

    try:
        conn.send(("done", handler(raw, progress, out_dir)))
    except Cancelled as exc:
        conn.send(("error", "cancelled", str(exc) or "cancelled"))
    except MemoryError:
        conn.send(("error", "memory", "the solve needed more memory than its limit"))
    except Exception as exc:  # noqa: BLE001 - reported to the parent with its type
        text = f"{type(exc).__name__}: {exc}"
        kind = "memory" if "bad_alloc" in text else "failed"
        conn.send(("error", kind, text))
    finally:
        conn.close()
        os._exit(0)  # no atexit handlers, no flush of the parent's inherited state


class _Child:
    """A forked child (os.fork: Celery's pool processes are daemonic, and multiprocessing
    refuses children to daemonic processes) in its own process group."""

    def __init__(self, target: Callable[[], None]) -> None:
        self.pid = os.fork()
        if self.pid == 0:  # the child: never returns
            try:
                target()
            finally:
                os._exit(1)
        self.exitcode: int | None = None

    def alive(self) -> bool:
        if self.exitcode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.exitcode = os.waitstatus_to_exitcode(status)
        return self.exitcode is None

    def join(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while self.alive() and time.monotonic() < deadline:
            time.sleep(0.02)

    def kill(self) -> None:
        for kill in (os.killpg, os.kill):  # its group (gcc too), or it before it made one
            with contextlib.suppress(ProcessLookupError, PermissionError):
                kill(self.pid, signal.SIGKILL)
        self.join(5)


def run_isolated(
    handler: Callable,
    raw: dict,
    out_dir: Path,
    on_progress: Callable[[dict[str, Any]], None],
    should_stop: Callable[[], BaseException | None],
    memory_limit_bytes: int | None,
    grace_s: float = 3.0,
) -> dict[str, Any]:
    """Run `handler(raw, progress, out_dir)` in a child and return its summary.

    on_progress(data) runs in this process for each report (it may raise Cancelled or
    LeaseLost: the child is then stopped and the exception re-raised). should_stop() is
    asked between reports: an exception it returns stops the child the same way.
    """
    parent, child = mp.Pipe()

    def start() -> None:
        parent.close()
        _child(handler, raw, out_dir, child, memory_limit_bytes)

    proc = _Child(start)
    child.close()
    stop: BaseException | None = None
    asked_at = None
    try:
        while True:
            if stop is None:
                stop = should_stop()
            if stop is not None and asked_at is None:
                asked_at = time.monotonic()
                with contextlib.suppress(OSError):
                    parent.send("stop")
            if asked_at is not None and time.monotonic() - asked_at > grace_s:
                proc.kill()  # it did not stop by itself: building, compiling, inside IPOPT
                raise stop
            try:
                ready = parent.poll(POLL_S)
                message = parent.recv() if ready else None
            except (EOFError, OSError):
                message = ("gone",)
            if message is None:
                continue
            if message[0] == "progress":
                if stop is None:
                    try:
                        on_progress(message[1])
                    except BaseException as exc:  # noqa: BLE001 - Cancelled, LeaseLost
                        stop = exc
                continue
            proc.join(10)
            if stop is not None:
                raise stop
            if message[0] == "done":
                return message[1]
            if message[0] == "error":
                _, kind, text = message
                if kind == "cancelled":
                    raise Cancelled(text)
                if kind == "memory":
                    limit = f"{memory_limit_bytes / 2**30:.1f} GiB" if memory_limit_bytes else "?"
                    raise SolveFailed(
                        f"out of memory: {text} (limit {limit} per job, setting"
                        " JOB_MEMORY_LIMIT_MB); a smaller mesh or fewer meshes need less"
                    )
                raise SolveFailed(text)
            code = proc.exitcode
            why = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
            raise SolveFailed(
                f"the solver process ended without a result ({why}); if it ran out of memory,"
                " a smaller mesh or fewer meshes need less"
            )
    finally:
        if proc.alive():
            proc.kill()
        parent.close()
