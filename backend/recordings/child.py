"""An upload's parse in a child process (issue 18, item 4).

Readers take the whole file as bytes and pandas holds the parsed frames: a parse needs
several times the file's size, and memory freed by Python's and the C allocators is rarely
given back to the OS, so parsing in the API process grew it for good (bench_upload_memory:
+526 MB kept after one 203 MB upload, +1.7 GB after four at once). Here the API only spools
the upload to disk; a short-lived child (forked from a forkserver that has the readers
imported already: ~50 ms to start, not ~1 s of imports) reads the spooled file, writes the streams'
Parquet files into a staging folder and sends back the small metadata
(backend.recordings.parse.ParsedUpload). Its memory goes with it.

The child runs under limits (UPLOAD_PARSE_*): its address space (RLIMIT_AS, on top of what
the imported libraries map), a wall-clock time, and how many run at once per API process.
A reader's MemoryError, a crash or a timeout ends that child only; the API answers 413/422.

Readers that hand a file name to a C library (C3D, Spike2) copy the upload to a temporary
file first. The child's temporary files go into a scratch folder beside the staging folder
(`<staging>.scratch`, in files/tmp), which the API removes after the child, however it
ended: a child killed at its time limit cannot remove its own copy, which in the system's
/tmp would stay there for good.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import logging
import multiprocessing as mp
import os
import resource
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.context import BaseContext
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import TYPE_CHECKING, Any

from backend.ingest import IngestError
from backend.recordings.parse import ParsedUpload, parse_here

if TYPE_CHECKING:
    from backend.settings import Settings

PR_SET_PDEATHSIG = 1
# imported once by the forkserver, so every parse starts with them loaded (~1 s otherwise)
PRELOAD = ["backend.recordings.child", "backend.ingest.readers", "pyarrow.parquet"]
KILL_WAIT_S = 10.0
MEMORY_WORDS = ("bad_alloc", "can't start new thread")
EXIT_WAIT_S = 2.0  # a child that has answered only has to exit
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ParseLimits:
    memory_bytes: int | None  # address space a parse may add to the parser's own; None: any
    time_s: float
    concurrency: int

    @classmethod
    def from_settings(cls, settings: Settings) -> ParseLimits:
        mb = settings.upload_parse_memory_mb
        return cls(
            mb * 2**20 if mb else None,
            settings.upload_parse_time_limit_s,
            settings.upload_parse_concurrency,
        )


class ParseOverMemory(Exception):
    """The parse needed more memory than UPLOAD_PARSE_MEMORY_MB allows."""

    def __init__(self, filename: str, limit_bytes: int | None) -> None:
        limit = f"the {limit_bytes / 2**20:.0f} MB" if limit_bytes else "the"
        super().__init__(
            f"{filename}: parsing it needs more memory than {limit} one upload's parse may "
            "use (UPLOAD_PARSE_MEMORY_MB); upload the recording in shorter files"
        )


class ParserBusy(Exception):
    """Every parse slot (UPLOAD_PARSE_CONCURRENCY) stayed taken for a whole time limit."""

    def __init__(self, filename: str, limits: ParseLimits) -> None:
        super().__init__(
            f"{filename}: {limits.concurrency} other uploads are being parsed; "
            "try again in a minute"
        )


class ChildParser:
    """A Parser (backend.recordings.parse) that runs the parse in a child under `limits`."""

    def __init__(self, limits: ParseLimits) -> None:
        self.limits = limits

    def __call__(
        self, path: Path, filename: str, device_kind: str | None, max_bytes: int, out_dir: Path
    ) -> ParsedUpload:
        with _slot(filename, self.limits):
            return _parse_in_child(path, filename, device_kind, max_bytes, out_dir, self.limits)


_SLOTS: dict[int, threading.BoundedSemaphore] = {}
_LOCK = threading.Lock()
_CONTEXT: list[BaseContext] = []


@contextlib.contextmanager
def _slot(filename: str, limits: ParseLimits) -> Iterator[None]:
    """One of UPLOAD_PARSE_CONCURRENCY parse slots of this process: a burst of uploads
    queues here instead of forking a large parse each."""
    with _LOCK:
        slots = _SLOTS.setdefault(
            limits.concurrency, threading.BoundedSemaphore(limits.concurrency)
        )
    if not slots.acquire(timeout=limits.time_s):
        raise ParserBusy(filename, limits)
    try:
        yield
    finally:
        slots.release()


def _context() -> BaseContext:
    """The forkserver context: children are forked from a clean single-threaded server, not
    from the API's threads, sockets and database connections."""
    with _LOCK:
        if not _CONTEXT:
            ctx = mp.get_context("forkserver")
            ctx.set_forkserver_preload(PRELOAD)
            _CONTEXT.append(ctx)
        return _CONTEXT[0]


def _parse_in_child(
    path: Path,
    filename: str,
    device_kind: str | None,
    max_bytes: int,
    out_dir: Path,
    limits: ParseLimits,
) -> ParsedUpload:
    ctx = _context()
    receive, send = ctx.Pipe(duplex=False)
    scratch = scratch_dir(out_dir)
    scratch.mkdir(parents=True, exist_ok=True)
    args = (send, path, filename, device_kind, max_bytes, out_dir, scratch, limits.memory_bytes)
    proc = ctx.Process(target=_child, args=args, name="startlab-parse", daemon=True)
    answered = False
    try:
        proc.start()
        send.close()  # the child holds the only writer: EOF when it dies
        if not receive.poll(limits.time_s):
            raise IngestError(
                filename,
                f"not parsed within the {limits.time_s:g} s limit (UPLOAD_PARSE_TIME_LIMIT_S)",
                expected="a recording that parses in time; upload a very long one in parts",
            )
        try:
            message = receive.recv()
        except EOFError:  # ended without a word: killed, or crashed in a C library
            proc.join(KILL_WAIT_S)
            raise _died(filename, proc.exitcode, limits) from None
        answered = True
        return _result(filename, message, limits)
    finally:
        send.close()
        receive.close()
        _reap(proc, EXIT_WAIT_S if answered else 0.0)
        shutil.rmtree(scratch, ignore_errors=True)


def scratch_dir(out_dir: Path) -> Path:
    """Where a parse's temporary files go (module docstring): beside its staging folder, so
    files/tmp's sweep (backend.storage.sweep_tmp) also removes what a killed API left."""
    return out_dir.with_name(f"{out_dir.name}.scratch")


def _reap(proc: BaseProcess, wait_s: float) -> None:
    """Wait up to `wait_s` for the child to end (it has answered), else kill it (timed out,
    or the API gave up on it); its files are the caller's to remove."""
    if proc.pid is None:  # never started
        return
    proc.join(wait_s)
    if proc.is_alive():
        proc.kill()
        proc.join(KILL_WAIT_S)
    if not proc.is_alive():
        proc.close()  # its sentinel's file descriptor, in a long-running API


def _result(filename: str, message: tuple[str, Any], limits: ParseLimits) -> ParsedUpload:
    kind, payload = message
    if kind == "ok":
        return payload
    if kind == "ingest":
        raise IngestError(**payload)
    if kind == "memory":
        raise ParseOverMemory(filename, limits.memory_bytes)
    raise IngestError(filename, f"could not be stored: {payload}", expected="a valid recording")


def _died(filename: str, exitcode: int | None, limits: ParseLimits) -> Exception:
    """Why a child ended without a word. Under RLIMIT_AS the C++ parts (Arrow, threads'
    storage) abort or crash when an allocation fails instead of raising MemoryError, so a
    death by signal under a memory limit is reported as that limit."""
    signalled = exitcode is not None and exitcode < 0
    how = f"signal {signal.Signals(-exitcode).name}" if signalled else f"exit code {exitcode}"
    log.warning("parse of %s ended without a result (%s)", filename, how)
    if signalled and limits.memory_bytes:
        return ParseOverMemory(filename, limits.memory_bytes)
    return IngestError(
        filename, f"the parser stopped ({how}) while reading it", expected="a valid recording"
    )


# --- in the child ---------------------------------------------------------------------


def _child(
    send: Connection,
    path: Path,
    filename: str,
    device_kind: str | None,
    max_bytes: int,
    out_dir: Path,
    scratch: Path,
    memory_bytes: int | None,
) -> None:
    _die_with_parent()
    tempfile.tempdir = str(scratch)  # the readers' copies for C libraries (module docstring)
    if memory_bytes:
        _limit_address_space(memory_bytes)
    try:
        message: tuple[str, Any] = (
            "ok",
            parse_here(path, filename, device_kind, max_bytes, out_dir),
        )
    except Exception as exc:  # noqa: BLE001 - every failure goes back to the API as data
        message = _failure(exc)
    send.send(message)
    send.close()


def _failure(exc: Exception) -> tuple[str, Any]:
    if _out_of_memory(exc):
        return ("memory", str(exc))
    if isinstance(exc, IngestError):
        fields = exc.to_dict()
        del fields["detail"]
        return ("ingest", fields)
    return ("failed", f"{type(exc).__name__}: {exc}")


def _out_of_memory(exc: BaseException | None) -> bool:
    """A MemoryError (numpy's, pyarrow's ArrowMemoryError), ENOMEM, a C++ bad_alloc or a
    thread without room for its stack, also when a reader wrapped it into an IngestError."""
    for _ in range(8):
        if exc is None:
            return False
        if isinstance(exc, MemoryError) or any(w in str(exc) for w in MEMORY_WORDS):
            return True
        if isinstance(exc, OSError) and exc.errno == errno.ENOMEM:
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def _die_with_parent() -> None:
    """Killed with the forkserver, which ends with the API: no parse outlives the API."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def _limit_address_space(extra_bytes: int) -> None:
    """RLIMIT_AS at what is mapped now (the imported libraries, ~1.4 GB of mostly untouched
    address space) plus `extra_bytes`, so the setting means what one parse may add."""
    with open("/proc/self/statm") as fh:
        mapped = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    limit = mapped + extra_bytes
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
