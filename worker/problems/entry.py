"""Entry points for the job service (`run_problem`) and the CLI (`solve_command`)."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from . import ergometer_predictive, ergometer_tracking, standing_start
from .contract import PRELIMINARY_DIR
from .runner import ProblemResult, run
from .store import LIBRARY, SolutionStore

PROBLEMS = {
    p.kind: p
    for p in (ergometer_predictive.PROBLEM, ergometer_tracking.PROBLEM, standing_start.PROBLEM)
}
# kind -> (settings class, run(settings, progress=None, models=None) -> ProblemResult)
KINDS = {kind: (p.settings, partial(run, p)) for kind, p in PROBLEMS.items()}


def settings_for(kind: str, settings: dict | None = None):
    if kind not in KINDS:
        raise ValueError(f"unknown problem {kind!r}; choose from {', '.join(KINDS)}")
    return KINDS[kind][0].from_dict(dict(settings or {}))


def run_problem(
    kind: str,
    settings: dict,
    progress: Callable[[dict], None] | None,
    out_dir: Path,
    store_dir: Path | None = None,
) -> dict:
    """Solve `kind` with `settings` (dict of the kind's settings class), save the result in
    out_dir (Parquet + JSON, see ProblemResult.save) and return the summary (JSON-safe).
    progress receives {iteration, objective, inf_pr, mesh_step, n_intervals, percent} after
    every IPOPT iteration, and {stage: "preliminary", ...summary} when the first mesh's
    answer is saved in out_dir/preliminary/; raising worker.ocp.Cancelled from it stops the
    solve and the exception propagates (nothing final is saved). store_dir: the solution
    store to warm-start from and add to (besides the library shipped with StartLab); None:
    the library only, nothing kept."""
    s = settings_for(kind, settings)
    roots = [d for d in (store_dir, LIBRARY) if d is not None]
    store = SolutionStore(roots, writable=store_dir)

    def preliminary(pr: ProblemResult) -> None:
        pr.save(out_dir / PRELIMINARY_DIR)
        if progress is not None:
            progress({"stage": PRELIMINARY_DIR, **_jsonable(_headline(pr.summary))})

    pr: ProblemResult = run(PROBLEMS[kind], s, progress, store=store, preliminary=preliminary)
    pr.save(out_dir)
    shutil.rmtree(out_dir / PRELIMINARY_DIR, ignore_errors=True)  # the final answer replaces it
    summary = dict(pr.summary)
    summary["out_dir"] = str(out_dir)
    return _jsonable(summary)


def _headline(summary: dict) -> dict:
    """The fields of a summary a progress event carries (no large tables)."""
    keep = ("objective", "mesh", "iterations", "converged", "optimal", "preliminary")
    extra = {k: v for k, v in summary.items() if k.startswith("final_") or k == "distance_5s"}
    return {**{k: summary.get(k) for k in keep}, **extra}


def _jsonable(d: dict) -> dict:
    return json.loads(json.dumps(d, default=_json_default))


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def load_trial(path: Path) -> dict:
    """Trial time series for tracking from CSV, Parquet or JSON with columns t, crank,
    crank_torque, hip, knee, ankle (s, rad, N m, rad)."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        return json.loads(path.read_text())
    fr = pd.read_parquet(path) if path.suffix.lower() == ".parquet" else pd.read_csv(path)
    return {c: fr[c].to_numpy().tolist() for c in fr.columns}


def solve_command(
    problem: str,
    athlete_file: Path | None,
    trial: Path | None,
    mesh: int | None,
    out_dir: Path,
    progress: Callable[[dict], None] | None = None,
) -> dict:
    """`startlab solve PROBLEM [--athlete F] [--trial F] [--mesh N] [--out DIR]`: prints
    nothing, returns the summary dict (see run_problem)."""
    from worker.sim.show import load_athlete

    settings: dict = {}
    if athlete_file is not None:
        settings["athlete"] = load_athlete(Path(athlete_file)).model_dump(mode="json")
    if trial is not None:
        if problem != "ergometer-tracking":
            raise ValueError("--trial is only used by ergometer-tracking")
        settings["trial"] = load_trial(Path(trial))
    elif problem == "ergometer-tracking":
        raise ValueError(
            "ergometer-tracking needs --trial FILE (t, crank, crank_torque, hip, knee, ankle)"
        )
    s = settings_for(problem, settings)
    if mesh is not None:
        s.solver.mesh = int(mesh)
    return run_problem(problem, s.to_dict(), progress, Path(out_dir))
