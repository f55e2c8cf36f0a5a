"""Solution store: every solved mesh of every result (IPOPT success, flagged or not), kept to
warm-start the next job from its nearest neighbour (issue 16, item 2).

What is kept per mesh: the scaled NLP vector and IPOPT's multipliers (lam_x, lam_g), the mesh's
structure signature and the job's settings as features. A mesh's solution can start another
job's NLP only when both NLPs have the same layout: same problem, model, scheme, torque model,
mesh, variable and constraint counts and scales (the `signature`, from the transcription).
Among those, the nearest by `distance` (largest relative difference over the numeric settings
that change the answer: athlete height and mass, segment overrides, strength, bicycle, duration,
inertia, bounds; the solver's own settings do not count) is used when it is within
`max_distance` (10 %: measured in bench/bench_store.py, README).

Why the multipliers: a primal start alone, however close, costs IPOPT nearly a cold solve on
these problems (bench/bench_restart.py: 279 iterations from the mesh's *own* solution, 5 with
its multipliers); a neighbour's multipliers help in proportion to its distance.

Layout: <root>/<signature>/<entry>.npz (w, lam_x, lam_g) + <entry>.json (features, objective,
mesh index, created); written atomically; a store root that cannot be written is read only.
Several roots are searched (the team's own, then the library that ships with StartLab,
worker/problems/library).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
import uuid
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

LIBRARY = Path(__file__).with_name("library")  # default-athlete solutions shipped with StartLab
# settings that do not change the NLP's answer, only how it is sought
IGNORED = ("solver.", "guess_", "label", "name")
MAX_DISTANCE = 0.10  # relative; measured up to 10 % (bench_store.py): never > 1.2x slower than cold
MAX_ENTRIES = 2000  # per signature; the oldest are removed beyond this


def features(settings: Mapping) -> dict[str, float]:
    """Numeric leaves of a settings dict by dotted path (lists by index), without the solver's
    and guess settings; non-numeric leaves go into `structure` instead."""
    out: dict[str, float] = {}
    for path, v in _leaves(settings):
        if path.startswith(IGNORED) or isinstance(v, bool) or not isinstance(v, int | float):
            continue
        out[path] = float(v)
    return out


def structure(settings: Mapping) -> str:
    """Hash of the settings' non-numeric leaves (model, scheme, torque model, a trial's
    samples...) and of which numeric leaves exist: equal for settings whose solutions can be
    compared by `distance`."""
    parts = []
    for path, v in _leaves(settings):
        if path.startswith(IGNORED):
            continue
        numeric = isinstance(v, int | float) and not isinstance(v, bool)
        parts.append(f"{path}={'#' if numeric else json.dumps(v)}")
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


def _leaves(d, prefix: str = "") -> Iterable[tuple[str, object]]:
    if isinstance(d, Mapping):
        for k in sorted(d):
            yield from _leaves(d[k], f"{prefix}{k}.")
    elif isinstance(d, list | tuple) and len(d) <= 8:  # bounds pairs; long lists are data
        for i, v in enumerate(d):
            yield from _leaves(v, f"{prefix}{i}.")
    elif isinstance(d, list | tuple):
        yield prefix.rstrip("."), hashlib.sha256(json.dumps(d).encode()).hexdigest()
    else:
        yield prefix.rstrip("."), d


def store_key(kind: str, settings_structure: str, nlp_signature: str) -> str:
    """Where a mesh's solutions are filed: the problem, its settings' `structure` and the
    NLP's layout (worker.ocp.transcription.nlp_signature)."""
    return hashlib.sha256(f"{kind}|{settings_structure}|{nlp_signature}".encode()).hexdigest()[:24]


def distance(a: Mapping[str, float], b: Mapping[str, float]) -> float:
    """Largest relative difference over the union of features (a missing one counts as 1)."""
    worst = 0.0
    for k in set(a) | set(b):
        if k not in a or k not in b:
            return 1.0
        scale = max(abs(a[k]), abs(b[k]), 1e-3)
        worst = max(worst, abs(a[k] - b[k]) / scale)
    return worst


@dataclass
class StoredMesh:
    signature: str
    features: dict[str, float]
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    objective: float
    source: str  # entry path, for the job's report
    distance: float = 0.0


class SolutionStore:
    """Reads from every root (in order), writes to `writable` (None: reads only)."""

    def __init__(
        self,
        roots: Sequence[Path | str],
        writable: Path | str | None = None,
        max_distance: float = MAX_DISTANCE,
    ):
        self.roots = [Path(r) for r in roots]
        self.writable = Path(writable) if writable is not None else None
        self.max_distance = max_distance

    def put(self, signature: str, feats: Mapping[str, float], nlp: dict, objective: float) -> None:
        """Keep one solved mesh (`nlp`: w, lam_x, lam_g, scaled, as IPOPT returned them)."""
        if self.writable is None:
            return
        d = self.writable / signature
        try:
            d.mkdir(parents=True, exist_ok=True)
            name = f"{time.strftime('%Y%m%dT%H%M%S')}-{uuid.uuid4().hex[:8]}"
            tmp = d / f".{name}.npz"
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **{k: np.asarray(nlp[k]) for k in ("w", "lam_x", "lam_g")})
            meta = {"features": dict(feats), "objective": float(objective)}
            (d / f".{name}.json").write_text(json.dumps(meta))
            os.replace(tmp, d / f"{name}.npz")
            os.replace(d / f".{name}.json", d / f"{name}.json")
            _prune(d)
        except OSError as exc:  # a full or read-only disk costs a warm start, not the job
            log.warning("solution store %s not written: %s", d, exc)

    def nearest(self, signature: str, feats: Mapping[str, float]) -> StoredMesh | None:
        """The stored mesh of `signature` nearest to `feats`, if within max_distance."""
        best: tuple[float, Path, dict] | None = None
        for root in self.roots:
            for meta_path in sorted((root / signature).glob("*.json")):
                try:
                    meta = json.loads(meta_path.read_text())
                except (OSError, ValueError):
                    continue
                dist = distance(feats, meta.get("features", {}))
                if dist <= self.max_distance and (best is None or dist < best[0]):
                    best = (dist, meta_path, meta)
        if best is None:
            return None
        dist, meta_path, meta = best
        try:
            with np.load(meta_path.with_suffix(".npz")) as z:
                w, lam_x, lam_g = z["w"], z["lam_x"], z["lam_g"]
        except (OSError, ValueError, KeyError):
            return None
        return StoredMesh(
            signature, meta["features"], w, lam_x, lam_g, meta["objective"], str(meta_path), dist
        )


def _prune(d: Path, keep: int = MAX_ENTRIES) -> None:
    files = sorted(d.glob("*.json"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in files[keep:]:
        old.unlink(missing_ok=True)
        old.with_suffix(".npz").unlink(missing_ok=True)


def build_library(kinds: Sequence[str]) -> None:
    """Solve each problem `kind` at its default settings into LIBRARY (the shipped starts)."""
    from .entry import PROBLEMS, settings_for
    from .runner import run

    for kind in kinds:
        t = time.perf_counter()
        s = settings_for(kind, {})
        pr = run(PROBLEMS[kind], s, store=SolutionStore([], writable=LIBRARY))
        print(
            f"{kind}: objective {pr.summary['objective']:.4f}, converged "
            f"{pr.convergence['converged']}, {time.perf_counter() - t:.0f} s -> {LIBRARY}"
        )


if __name__ == "__main__":  # python -m worker.problems.store ergometer-predictive ...
    import sys

    build_library(sys.argv[1:] or ["ergometer-predictive"])
