"""bench/peer_moco.py: the StartLab half on a small mesh (fast), and the whole script when
opensim is installed (the `peer` extra; it runs Moco in a child process)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "bench" / "peer_moco.py"


def load_script():
    spec = importlib.util.spec_from_file_location("peer_moco", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def args(**kw) -> Namespace:
    base = dict(
        intervals=10,
        duration=0.5,
        tol=1e-6,
        max_iter=500,
        effort_weight=1e-3,
        guess_final_angle=2.5,
        kcm="Bordalba2023",
        moco_hessian="limited-memory",
        moco_parallel=1,
        moco_dynamics="explicit",
        moco_log=None,
    )
    base.update(kw)
    return Namespace(**base)


def test_startlab_half_small_mesh():
    pm = load_script()
    spec = pm.make_spec(args())
    r = pm.run_startlab(spec)
    assert r["success"], r["status"]
    q = np.asarray(r["q"])
    assert len(r["t"]) == 2 * 10 + 1  # Hermite-Simpson points
    theta_f, effort = pm.objective_terms(spec, r)
    assert theta_f > spec["q0"][0] + 0.1  # the crank moved forward
    assert r["objective"] == pytest.approx(-theta_f + effort, rel=1e-6, abs=1e-6)
    assert q[0, 0] == pytest.approx(spec["q0"][0])
    assert pm.loop_error(spec, q) <= 5e-5 * (1 + 1e-6)
    # the check samples are on the constraint manifold
    s = pm.check_samples(spec)
    m, p = spec["_model"], spec["_p"]
    for qk, qdk in zip(s["q"], s["qd"], strict=True):
        assert np.abs(np.asarray(m.constraints(qk, p))).max() < 1e-10
        assert np.abs(np.asarray(m.constraint_velocity(qk, qdk, p))).max() < 1e-9


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("opensim") is None, reason="opensim not installed")
def test_whole_script_tiny(tmp_path):
    out = tmp_path / "figures.json"
    cmd = [sys.executable, str(SCRIPT), "--intervals", "8", "--duration", "0.5"]
    cmd += ["--guess-final-angle", "2.5", "--json", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    res = json.loads(out.read_text())
    assert "error" not in res["Moco"], res["Moco"]
    assert res["model_check_max_diff"] < 1e-6  # Simbody and StartLab: same q̈
    assert res["Moco"]["final_goal_error"] < 1e-9
