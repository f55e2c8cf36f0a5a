"""Solution container with Parquet + JSON persistence.

On-disk layout of `Solution.save(dir)` (stable; the REST API and dashboard rely on it):

    dir/metadata.json              see `Solution.metadata()`; "format": "startlab-ocp-result/1"
    dir/trajectory_<phase>.parquet one row per collocation point of the phase, columns:
        t         absolute time [s] (phases follow each other; first phase starts at 0)
        tau       phase-local normalised time in [0, 1]
        interval  index of the collocation interval the point starts (last node: N-1)
        is_node   True at mesh nodes, False at Hermite-Simpson interval midpoints
        <name>    one column per state, control and algebraic variable, by its declared name
                  (metadata.json lists which names are states / controls / algebraics)
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .guess import Guess, PhaseGuess

FORMAT = "startlab-ocp-result/1"


def code_version() -> str:
    """`git describe` of the checkout when available, else the installed package version."""
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        from importlib.metadata import version

        return f"startlab {version('startlab')}"
    except Exception:  # noqa: BLE001 - any metadata failure just means unknown
        return "unknown"


@dataclass
class PhaseTrajectory:
    name: str
    states: list[str]
    controls: list[str]
    algebraics: list[str]
    frame: pd.DataFrame  # columns as documented in the module docstring
    duration: float
    mesh: np.ndarray  # normalised breakpoints tau_0 = 0 < ... < tau_N = 1

    def values(self, names: list[str]) -> np.ndarray:
        return self.frame[names].to_numpy().T

    @property
    def t(self) -> np.ndarray:
        return self.frame["t"].to_numpy()

    @property
    def nodes(self) -> pd.DataFrame:
        return self.frame[self.frame["is_node"]]


@dataclass
class Solution:
    scheme: str
    phases: dict[str, PhaseTrajectory]
    parameters: dict[str, float]
    objective: float
    stats: dict
    convergence: dict | None = None
    settings: dict = field(default_factory=dict)
    accuracy: dict = field(default_factory=dict)  # max defect / path violation / algebraic
    version: str = field(default_factory=code_version)
    # In-memory only: exact continuous solution and multipliers for warm starts.
    _sampler: object | None = field(default=None, repr=False, compare=False)
    _lam: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)
    # the NLP's own solution {signature, w, lam_x, lam_g} (Guess.nlp; worker/problems/store.py)
    _nlp: dict | None = field(default=None, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return bool(self.stats.get("success", False))

    def phase(self, name: str | None = None) -> PhaseTrajectory:
        return self.phases[name] if name is not None else next(iter(self.phases.values()))

    @property
    def breakpoints(self) -> dict[str, np.ndarray]:
        """The mesh: each phase's breakpoints in normalised time."""
        return {name: ph.mesh for name, ph in self.phases.items()}

    @property
    def can_sample(self) -> bool:
        """True while the scheme's interpolating polynomials are in memory (not after load)."""
        return self._sampler is not None

    def sample(self, phase: str, tau) -> tuple[np.ndarray, float]:
        """(W, T): states, controls and algebraics (rows, unscaled) of `phase` at normalised
        times `tau` in [0, 1] from the scheme's own interpolating polynomials (Hermite cubic
        states for Hermite-Simpson, linear controls), and the phase duration. Only for an
        in-memory result (`can_sample`); a loaded one holds the collocation points only."""
        if self._sampler is None:
            raise ValueError("sampling needs the in-memory Solution (interpolating polynomials)")
        return self._sampler(phase, np.asarray(tau, float))

    def to_guess(self, with_duals: bool = False, carry: bool = False) -> Guess:
        """Warm-start guess. In memory it samples the scheme's own polynomials (exact onto a
        new mesh); after `load` it interpolates the stored points linearly. with_duals: the
        multipliers as they are (the same mesh, see `Guess`); carry: the multipliers to map
        onto a mesh refining this one (in memory, worker/ocp/carry.py)."""
        g = Guess(p=dict(self.parameters))
        if self._sampler is not None:
            g.sampler = self._sampler
            if carry and self._nlp is not None:
                g.coarser = {
                    "nodes": self.breakpoints,
                    "lam_x": self._nlp["lam_x"],
                    "lam_g": self._nlp["lam_g"],
                }
        else:
            for name, ph in self.phases.items():
                fr = ph.frame
                cols = [*ph.states, *ph.controls, *ph.algebraics]
                g.phases[name] = PhaseGuess(
                    t=fr["tau"].to_numpy() * ph.duration,
                    values={c: fr[c].to_numpy() for c in cols},
                    duration=ph.duration,
                )
        if with_duals and self._lam is not None:
            g.lam_x, g.lam_g = self._lam
        return g

    def metadata(self) -> dict:
        return {
            "format": FORMAT,
            "version": self.version,
            "scheme": self.scheme,
            "objective": self.objective,
            "parameters": self.parameters,
            "stats": self.stats,
            "convergence": self.convergence,
            "accuracy": self.accuracy,
            "settings": self.settings,
            "phases": [
                {
                    "name": ph.name,
                    "states": ph.states,
                    "controls": ph.controls,
                    "algebraics": ph.algebraics,
                    "duration": ph.duration,
                    "mesh": ph.mesh.tolist(),
                    "file": f"trajectory_{ph.name}.parquet",
                }
                for ph in self.phases.values()
            ],
        }

    def save(self, directory: str | Path) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        write_frames(d, "trajectory", {name: ph.frame for name, ph in self.phases.items()})
        write_json(d / "metadata.json", self.metadata())
        return d

    @classmethod
    def load(cls, directory: str | Path) -> Solution:
        d = Path(directory)
        meta = read_json(d / "metadata.json")
        if meta.get("format") != FORMAT:
            raise ValueError(f"unknown result format {meta.get('format')!r}")
        phases = {}
        for m in meta["phases"]:
            phases[m["name"]] = PhaseTrajectory(
                name=m["name"],
                states=m["states"],
                controls=m["controls"],
                algebraics=m["algebraics"],
                frame=pd.read_parquet(d / m["file"]),
                duration=m["duration"],
                mesh=np.asarray(m["mesh"]),
            )
        return cls(
            scheme=meta["scheme"],
            phases=phases,
            parameters=meta["parameters"],
            objective=meta["objective"],
            stats=meta["stats"],
            convergence=meta["convergence"],
            settings=meta["settings"],
            accuracy=meta["accuracy"],
            version=meta["version"],
        )


def write_frames(directory: Path, prefix: str, frames: dict[str, pd.DataFrame]) -> None:
    """One Parquet file `<prefix>_<name>.parquet` per frame."""
    for name, fr in frames.items():
        fr.to_parquet(directory / f"{prefix}_{name}.parquet", index=False)


def write_json(path: Path, data: dict) -> None:
    """Metadata as indented plain JSON (`jsonable`)."""
    path.write_text(json.dumps(jsonable(data), indent=2))


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def jsonable(o):
    """Plain-JSON copy of metadata (NumPy values, non-finite floats as strings)."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return jsonable(o.tolist())
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, float) and not np.isfinite(o):
        return str(o)
    return o
