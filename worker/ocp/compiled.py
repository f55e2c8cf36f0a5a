"""Per-interval functions and their derivatives as compiled C, cached on disk.

Why: the NLP is an MX graph over one mapped SX function per phase interval (transcription.py);
its Jacobian and Hessian are mapped derivative functions of that SX function, which CasADi's
virtual machine evaluates node by node. Compiling them (gcc -O1) makes them 3-5x faster, and
because the interval function does not depend on the number of intervals, the same objects serve
every mesh of a refinement sequence and every later run with the same athlete and settings.

Derivative strategy (measured on the 5.5 s ergometer predictive, 200 HS intervals, bench
figures in the README): with CasADi's default, the NLP Jacobian and Hessian come from
forward-mode sweeps with one code copy per direction (~60 colours); with `enable_forward`
off they come from the symbolic sparse Jacobian of the interval function and of its adjoint
(`jac_<f>`, `jac_adj1_<f>`), which is smaller code: VM evaluation Jacobian 42 -> 25 ms,
Hessian 88 -> 66 ms; compiled 10 / 12 ms (bench/bench_derivatives.py, idle VM). Compiling the
whole NLP instead (nlpsol jit) took 51 s of gcc per mesh (the forward-mode code is ~60x the
size) for 12 / 11 ms.

Cache: CasADi's shell compiler calls ``<compiler> <flags> -c <src>.c -o <obj>.o``; the
compiler given to it is a small wrapper script that keys the object on the SHA-256 of the
source (in a directory per compiler version and flags) and copies a cached object instead of
compiling. Directory: $STARTLAB_JIT_CACHE, else $XDG_CACHE_HOME/startlab/jit, else
~/.cache/startlab/jit; safe to delete. Without a C compiler the functions stay in the VM, and
STARTLAB_JIT=0 keeps them there whatever the settings ask (the test suite sets it; its tests of
this module turn it back on).
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import shutil
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path

from worker.proc import pid_alive

log = logging.getLogger(__name__)

CACHE_ENV = "STARTLAB_JIT_CACHE"
SWITCH_ENV = "STARTLAB_JIT"
DEFAULT_FLAGS = ("-O1",)  # -O0: Jacobian no faster than the VM; -O2: longer gcc, no gain here
# Derivative levels that get the same options: the NLP needs adj1 (gradient), jac (Jacobian)
# and jac_adj1 (Hessian) of the interval function.
DERIVATIVE_DEPTH = 2
JIT_NAME = "startlab_jit"  # prefix of the generated sources (must be a C identifier)
MAX_CACHED_OBJECTS = 400  # oldest (by use) removed beyond this; ~0.1-1 MB each

WRAPPER = """#!/bin/sh
# StartLab JIT object cache (worker/ocp/compiled.py). Called by CasADi's shell compiler as
#   <this> <flags> -c <src> -o <obj>
out=""; src=""; prev=""
for a in "$@"; do
  [ "$prev" = "-o" ] && out="$a"
  case "$a" in *.c) src="$a";; esac
  prev="$a"
done
dir="{objects}"
key=$(sha256sum "$src" | cut -c1-40)
if [ -f "$dir/$key.o" ] && cp "$dir/$key.o" "$out" 2>/dev/null; then
  touch "$dir/$key.o"
  exit 0
fi
# The compiler (its own session: cc1 and as with it) ends with the process that asked for
# it, e.g. a worker's warm-up stopped with StartLab: CasADi's `sh -c` reparented means that
# process has died.
field() { cut -d' ' -f"$2" "/proc/$1/stat" 2>/dev/null; }
caller=$PPID
owner=$(field "$caller" 4)
setsid "{cc}" "$@" &
job=$!
while [ -e "/proc/$job" ] && [ "$(field "$job" 3)" != Z ]; do
  if [ "$(field "$caller" 4)" != "$owner" ]; then kill -s KILL -- "-$job"; exit 1; fi
  sleep 0.1
done
wait "$job" || exit $?
mkdir -p "$dir" && cp "$out" "$dir/$key.o.$$" && mv "$dir/$key.o.$$" "$dir/$key.o"
exit 0
"""


def jit_enabled() -> bool:
    """False when $STARTLAB_JIT is 0/false/no/off."""
    return os.environ.get(SWITCH_ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def cache_dir() -> Path:
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "startlab" / "jit"


def find_compiler() -> str | None:
    """Path of the C compiler ($CC, else gcc, else cc), or None."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and (path := shutil.which(name)):
            return path
    return None


def _compiler_id(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
        return out.stdout
    except (OSError, subprocess.SubprocessError):
        return cc


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    tmp.chmod(0o755)
    tmp.replace(path)


def _prune(objects: Path, keep: int = MAX_CACHED_OBJECTS) -> None:
    files = sorted(objects.glob("*.o"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in files[keep:]:
        old.unlink(missing_ok=True)


def _remove_dead_scratch(scratch_root: Path) -> None:
    """Scratch directories of processes that died mid-compile (crash, SIGKILL)."""
    for d in scratch_root.glob("*"):
        if d.is_dir() and d.name.isdigit() and not pid_alive(int(d.name)):
            shutil.rmtree(d, ignore_errors=True)


PROBE = (
    "#include <math.h>\n#include <string.h>\ndouble startlab_probe(double x) { return sin(x); }\n"
)


def _toolchain_error(cc: str, scratch: Path) -> str | None:
    """Compile a file with the headers CasADi's generated code includes; None if it works
    (e.g. gcc without libc6-dev fails here, not in the middle of an NLP build)."""
    src, obj = scratch / "probe.c", scratch / "probe.o"
    src.write_text(PROBE)
    try:
        r = subprocess.run(
            [cc, "-fPIC", "-c", str(src), "-o", str(obj)],
            capture_output=True,
            text=True,
            timeout=60,
        )
    except (OSError, subprocess.SubprocessError) as exc:
        return f"{cc} cannot run ({exc})"
    finally:
        src.unlink(missing_ok=True)
        obj.unlink(missing_ok=True)
    return None if r.returncode == 0 else f"{cc} cannot compile C: {r.stderr.strip()[:300]}"


# per (cache root, compiler, flags, pid): (wrapper script, scratch directory) or the reason
# compiled code is unavailable (kept, so the check and its warning happen once per process)
_prepared: dict[tuple, tuple[Path, Path] | str] = {}


def _prepare(cc: str, root: Path, flags: tuple[str, ...]) -> tuple[Path, Path] | str:
    for tool, package in (("sha256sum", "coreutils"), ("setsid", "util-linux")):
        if shutil.which(tool) is None:
            return f"{tool} ({package}) not found for the object cache"
    tag = hashlib.sha256(f"{cc}\n{_compiler_id(cc)}\n{' '.join(flags)}".encode()).hexdigest()
    objects = root / tag[:16]
    try:
        objects.mkdir(parents=True, exist_ok=True)
        _remove_dead_scratch(root / "scratch")
        scratch = root / "scratch" / str(os.getpid())
        scratch.mkdir(parents=True, exist_ok=True)
        script = root / f"cc-{tag[:16]}.sh"
        text = WRAPPER.replace("{objects}", str(objects)).replace("{cc}", cc)
        if not script.exists() or script.read_text() != text:
            _write_atomic(script, text)
        _prune(objects)
    except OSError as exc:
        return f"JIT cache {root} not usable ({exc}); set {CACHE_ENV}"
    error = _toolchain_error(cc, scratch)
    return error if error is not None else (script, scratch)


def prepare_cache(flags: tuple[str, ...] = DEFAULT_FLAGS) -> tuple[Path, Path] | None:
    """(wrapper script, this process's scratch directory) for `flags`, or None when compiled
    code is unavailable (no C compiler, a compiler that cannot build C, an unusable cache
    directory); the reason is logged once per process."""
    cc = find_compiler()
    root = cache_dir()
    key = (str(root), cc, flags, os.getpid())
    got = _prepared.get(key)
    if isinstance(got, tuple) and got[0].exists() and got[1].exists():
        return got
    if isinstance(got, str):
        return None
    got = "no C compiler found (CC, gcc, cc)" if cc is None else _prepare(cc, root, flags)
    _prepared[key] = got
    if isinstance(got, str):
        log.warning("compiled interval functions unavailable, using CasADi's VM: %s", got)
        return None
    return got


_cwd_lock = threading.Lock()


@contextlib.contextmanager
def build_directory(jit: bool, flags: tuple[str, ...] = DEFAULT_FLAGS) -> Iterator[None]:
    """Run NLP construction (where CasADi generates and compiles the derivative functions)
    inside the cache's scratch directory: CasADi writes the C sources to the working
    directory, which need not be writable (the container's /app is not). chdir is
    process-wide, hence the lock; solves build one NLP at a time anyway."""
    prepared = prepare_cache(flags) if jit and jit_enabled() else None
    if prepared is None:
        yield
        return
    scratch = prepared[1]
    with _cwd_lock:
        old = os.getcwd()
        os.chdir(scratch)
        try:
            yield
        finally:
            os.chdir(old)
            # the sources were only needed by the compiler (CasADi's own cleanup would look
            # for them relative to the working directory of the moment it unloads them)
            for src in scratch.glob(f"{JIT_NAME}*.c"):
                src.unlink(missing_ok=True)


def derivative_options(jit: bool, flags: tuple[str, ...] = DEFAULT_FLAGS) -> dict:
    """Options for an interval Function: Jacobian-based derivatives and, when `jit` and a C
    compiler exist, compiled (cached) code for it and its derivatives up to DERIVATIVE_DEPTH."""
    level: dict = {"enable_forward": False}
    if jit and jit_enabled():
        prepared = prepare_cache(flags)
        if prepared is not None:
            script, scratch = prepared
            level.update(
                jit=True,
                compiler="shell",
                jit_cleanup=False,  # build_directory removes the sources
                jit_temp_suffix=True,  # unique names: threads of one process may compile
                jit_name=JIT_NAME,
                jit_options={
                    "compiler": str(script),
                    "flags": list(flags),
                    "name": str(scratch / "obj"),
                    "verbose": False,
                },
            )
    opts = dict(level)
    inner = opts
    for _ in range(DERIVATIVE_DEPTH):
        inner["der_options"] = dict(level)
        inner = inner["der_options"]
    return opts
