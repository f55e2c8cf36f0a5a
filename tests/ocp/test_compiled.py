"""Compiled interval functions (worker/ocp/compiled.py): same NLP as the VM, objects cached on
disk and reused across solves, scratch sources cleaned up, graceful fallback without gcc."""

from __future__ import annotations

import os
import shutil
import stat
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from tests.ocp import problems as pr
from worker.ocp import compiled, solve
from worker.ocp.guess import initial_vector
from worker.ocp.ipopt import IpoptSolver
from worker.ocp.transcription import Transcription

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")


@pytest.fixture
def jit_cache(tmp_path, monkeypatch) -> Path:
    """A fresh cache, JIT switched on, and a CC that logs each real compilation."""
    log = tmp_path / "cc.log"
    cc = tmp_path / "logging-gcc"
    cc.write_text(f'#!/bin/sh\necho "$*" >> {log}\nexec {shutil.which("gcc")} "$@"\n')
    cc.chmod(cc.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv(compiled.SWITCH_ENV, "1")
    monkeypatch.setenv(compiled.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(cc))
    return tmp_path


def _compilations(root: Path) -> int:
    log = root / "cc.log"
    lines = log.read_text().splitlines() if log.exists() else []
    # generated sources only: not the --version query nor the toolchain probe
    return sum(" -c " in f" {line} " and "probe.c" not in line for line in lines)


def test_compiled_solve_matches_vm_and_reuses_cached_objects(jit_cache, tmp_path, monkeypatch):
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    vm = solve(pr.pendulum_dae(), mesh=20, jit=False)
    assert _compilations(jit_cache) == 0
    c1 = solve(pr.pendulum_dae(), mesh=20, jit=True)
    n_first = _compilations(jit_cache)
    assert n_first >= 3  # interval function, its adjoint, Jacobian, Jacobian of the adjoint
    assert c1.success and vm.success
    assert c1.objective == pytest.approx(vm.objective, rel=1e-9)
    assert c1.stats["iterations"] == vm.stats["iterations"]
    # Another mesh: the interval function does not depend on N, so nothing is recompiled.
    c2 = solve(pr.pendulum_dae(), mesh=40, jit=True, guess=c1.to_guess())
    assert c2.success and _compilations(jit_cache) == n_first
    # Nothing left where CasADi writes its sources, nor in the scratch directory.
    assert list(work.iterdir()) == []
    scratch = Path(os.environ[compiled.CACHE_ENV]) / "scratch" / str(os.getpid())
    assert list(scratch.glob("*.c")) == []
    assert len(list(Path(os.environ[compiled.CACHE_ENV]).glob("*/*.o"))) == n_first


def test_compiled_derivatives_equal_vm_derivatives(jit_cache):
    ocp = pr.brachistochrone()
    values = {}
    for jit in (False, True):
        with compiled.build_directory(jit):
            tr = Transcription(ocp, 15, jit=jit)
            ip = IpoptSolver(tr)
        w0, _ = initial_vector(tr, None)
        lam = np.linspace(-1.0, 1.0, len(tr.lbg))
        hess = ip.solver.get_function("nlp_hess_l")
        jac = ip.solver.get_function("nlp_jac_g")
        args = {"x": w0, "p": [], "lam_f": 1.0, "lam_g": lam}
        values[jit] = [
            np.asarray(ca.densify(f(*[args.get(n, 0) for n in f.name_in()])[-1]))
            for f in (hess, jac)
        ]
    assert _compilations(jit_cache) > 0
    for a, b in zip(values[False], values[True], strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)


def test_switch_off_and_no_compiler_fall_back_to_the_vm(jit_cache, monkeypatch, caplog):
    monkeypatch.setenv(compiled.SWITCH_ENV, "0")
    assert "jit" not in compiled.derivative_options(True)
    r = solve(pr.brachistochrone(), mesh=15, jit=True)
    assert r.success and _compilations(jit_cache) == 0

    monkeypatch.setenv(compiled.SWITCH_ENV, "1")
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    with caplog.at_level("WARNING"):
        opts = compiled.derivative_options(True)
    assert "jit" not in opts and "no C compiler" in caplog.text
    assert opts["enable_forward"] is False  # the derivative strategy is kept either way
    assert solve(pr.brachistochrone(), mesh=15, jit=True).success
    assert _compilations(jit_cache) == 0


def test_a_compiler_that_cannot_build_c_means_the_vm_not_a_failed_solve(
    jit_cache, monkeypatch, caplog
):
    """E.g. gcc without the libc headers: found by a probe before any NLP is built."""
    broken = jit_cache / "broken-cc"
    broken.write_text('#!/bin/sh\necho "fatal error: math.h: No such file" >&2\nexit 1\n')
    broken.chmod(broken.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("CC", str(broken))
    with caplog.at_level("WARNING"):
        r = solve(pr.brachistochrone(), mesh=15, jit=True)
    assert r.success
    assert "cannot compile C" in caplog.text and "math.h" in caplog.text
    assert caplog.text.count("unavailable") == 1  # once per process, not per function


def test_an_unusable_cache_directory_means_the_vm(jit_cache, monkeypatch, caplog):
    blocker = jit_cache / "not-a-directory"
    blocker.write_text("")
    monkeypatch.setenv(compiled.CACHE_ENV, str(blocker / "jit"))
    with caplog.at_level("WARNING"):
        assert solve(pr.brachistochrone(), mesh=15, jit=True).success
    assert "not usable" in caplog.text and _compilations(jit_cache) == 0


def test_scratch_of_a_dead_process_is_removed(jit_cache):
    root = Path(os.environ[compiled.CACHE_ENV])
    dead = root / "scratch" / "999999999"
    dead.mkdir(parents=True)
    (dead / "startlab_jitXYZ.c").write_text("/* left by a crash */")
    compiled._prepared.clear()
    assert compiled.prepare_cache() is not None
    assert not dead.exists()
    assert (root / "scratch" / str(os.getpid())).is_dir()
