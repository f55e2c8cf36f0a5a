"""MKL PARDISO as IPOPT's linear solver, optional (issue 16's measured lever).

IPOPT in CasADi's wheel can load a PARDISO library at runtime (`linear_solver=pardiso`,
`pardisolib=<path>`) but expects the pardiso-project.org API; `native/startlab_pardiso.c`
translates it to Intel MKL's PARDISO (PyPI `mkl`, installed without its dependencies: only
the sequential threading layer is used). This module finds MKL, builds the translation
library once into the compiled-code cache (compiled.cache_dir()/pardiso, keyed by source and
MKL path) and says which linear solver a mesh uses.

Choice (worker configuration, never a request's: `solver.ipopt_extra` refuses linear solver
options): $STARTLAB_LINEAR_SOLVER = "mumps" (default) or "pardiso". With "pardiso" the first
mesh of a refinement sequence still uses MUMPS and the later ones PARDISO: measured on the
5.5 s ergometer (issue 16) MUMPS-then-PARDISO reached MUMPS's optimum in 42 s instead of 73 s,
PARDISO everywhere another optimum: on a problem with many optima the first mesh picks one.
Not the default: over four new athletes cold (2026-12-25, ocp README Findings) three reached
MUMPS's optima 20-30 % sooner, but the fourth's 200-interval mesh ran to 1000 iterations
and ended flagged, not converged (MUMPS: 285 iterations, converged); no setting of IPOPT's
PARDISO options tried solved both it and the tracking fit (ocp README Findings). So a
PARDISO mesh that fails, or diverges after nearly reaching feasibility
(`mesh.PardisoDivergence`), is solved again with MUMPS from the same start, and its
record says so (`guard`).
A problem with one natural start (no second start: a tracking fit starts from its trial)
uses PARDISO on its first mesh too: the synthetic 5.5 s tracking fit (2026-12-25) reached
MUMPS's fit (objective within 3e-9 relative, the same inertia) in 141 s against 258 s, its
first answer in 64 s against 107 s. `pardiso_repeated_perturbation_means_singular` is on
(without it the 100/200-interval meshes did not converge). When MKL or a C compiler is
missing the solver stays MUMPS and the reason is logged once.
"""

from __future__ import annotations

import ctypes.util
import hashlib
import logging
import os
import subprocess
import sys
from functools import cache
from pathlib import Path

from .compiled import cache_dir, find_compiler

log = logging.getLogger(__name__)

SOLVER_ENV = "STARTLAB_LINEAR_SOLVER"
MKL_ENV = "STARTLAB_MKL_RT"  # explicit path of libmkl_rt.so
SOURCE = Path(__file__).with_name("native") / "startlab_pardiso.c"
# IPOPT options of the PARDISO path besides linear_solver and pardisolib
PARDISO_OPTIONS = {"pardiso_repeated_perturbation_means_singular": "yes"}


def find_mkl() -> Path | None:
    """libmkl_rt: $STARTLAB_MKL_RT, else the environment's lib/ (pip's `mkl` wheel puts it
    there), else the system's."""
    if env := os.environ.get(MKL_ENV):
        return Path(env) if Path(env).is_file() else None
    for lib in sorted(Path(sys.prefix, "lib").glob("libmkl_rt.so*")):
        return lib
    found = ctypes.util.find_library("mkl_rt")
    return Path(found) if found and Path(found).is_absolute() else None


@cache
def pardiso_library() -> Path | None:
    """Path of the built translation library, or None (reason logged) without MKL or gcc."""
    mkl, cc = find_mkl(), find_compiler()
    if mkl is None or cc is None:
        log.warning("PARDISO unavailable (%s); using MUMPS", "no MKL" if mkl is None else "no gcc")
        return None
    key = hashlib.sha256(SOURCE.read_bytes() + str(mkl).encode()).hexdigest()[:16]
    out = cache_dir() / "pardiso" / f"libstartlab_pardiso-{key}.so"
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f"{out.name}.{os.getpid()}.tmp")
    cmd = [cc, "-shared", "-fPIC", "-O2", f'-DSTARTLAB_MKL_RT="{mkl}"', str(SOURCE), "-o", str(tmp)]
    r = subprocess.run([*cmd, "-ldl"], capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        log.warning("PARDISO library not built (%s); using MUMPS", r.stderr.strip()[:300])
        return None
    tmp.replace(out)
    return out


def linear_solver(mesh_index: int, first_mesh_too: bool = False) -> str:
    """The linear solver of mesh `mesh_index` (module docstring); `first_mesh_too`: the
    problem has one natural start, so PARDISO may solve its first mesh as well."""
    wanted = os.environ.get(SOLVER_ENV, "mumps").strip().lower()
    if wanted not in ("mumps", "pardiso"):
        log.warning("%s=%r is not mumps or pardiso; using MUMPS", SOLVER_ENV, wanted)
        return "mumps"
    allowed = mesh_index > 0 or first_mesh_too
    if wanted == "pardiso" and allowed and pardiso_library() is not None:
        return "pardiso"
    return "mumps"


def ipopt_options(solver: str) -> dict:
    """IPOPT options (without the ipopt. prefix) for `solver`."""
    if solver != "pardiso":
        return {}
    return {"pardisolib": str(pardiso_library()), **PARDISO_OPTIONS}
