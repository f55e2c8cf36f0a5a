"""Mesh refinement: the one loop that solves, doubles the mesh and warm-starts until the answer
stops depending on the mesh.

Mesh sequence: `settings.mesh` intervals, then doubled, each mesh warm-started from the
previous solution through the scheme's own interpolating polynomials (`Solution.to_guess`), up
to `settings.max_meshes` meshes (one when `settings.refine` is off). With
`settings.carry_multipliers` its multipliers are mapped onto the new intervals too and IPOPT
warm-starts from both (worker/ocp/carry.py); without, IPOPT computes its own first multipliers
and pushes the point off its bounds. A mesh is *relaxed* when
its problem uses a looser band than the final one (continuation, see `RefinementHooks.stage`);
relaxed meshes warm-start the next one but are never compared for convergence.

Second start (`settings.second_start`, robustness): on a cold first mesh, a forked child
solves the same NLP from the problem's perturbed guess (`RefinementHooks.second_guess`) on
the second core while this process solves the main one; the better successful, unflagged
answer is refined (the child's, if better, adopted: `solve.adopt`, no iteration here) and
both objectives and their relative spread go into the first mesh's record
(`second_start`). These problems have many local optima: the spread says how much the answer
depends on the start. The main answer is announced (`RefinementHooks.solved`) before waiting
for the child. The child is bounded by iterations, never by wall time, so that which answer
is kept does not depend on the machine's load (issue 16, "the same answer twice"): it may
take SECOND_START_ITER_FACTOR times the main solve's IPOPT iterations (both counted over
both attempts of a guarded mesh; at least SECOND_START_MIN_ITER, at most settings.max_iter;
`iteration_bound` in the record). It learns that bound only when the main
solve ends, possibly past it; a child past its bound is stopped and counted as not done
whenever it would have ended, so the outcome depends on its iteration count alone. The main
process waits for it whatever the wall time, repeating its last progress report meanwhile
(the callback's cancel still stops both), and stops it only when it looks hung (no answer
after max(HUNG_MIN_S, HUNG_FACTOR x the main solve's time)). A stopped child is reported:
`stopped` with `stop_reason`.

Solved ahead (`settings.solve_ahead`, doubling refinement): when the first mesh starts from a
stored solution there is no second start and the second core is free; when the store also
holds a start for the finest mesh, that mesh does not depend on the coarser ones. A forked
child then solves it from its stored start while this process solves the coarser meshes; on
reaching it this process adopts the child's answer (`solve.adopt`: its point, multipliers
and objective on this process's own transcription, no iteration here).
The answer is the sequential loop's (same NLP, same start) whatever the load: this process
waits for the child (reporting the child's progress, `ChildProgress`, or else its own last
report again, so a cancel still stops both). A
child that failed or found no stored start leaves the mesh to this process as before. The
child's work is in the mesh's record (`solved_ahead`).

The next meshes solved ahead (`settings.solve_ahead`, doubling refinement, a cold first mesh
with a second start): while this process waits for the second start, another forked child
(`NextMeshAhead`) refines the main answer, mesh after mesh as this loop would, until the
rule accepts one, so the wait is not lost. Main answer kept: this process adopts the child's
answers, as above, and goes on by itself past the child's last; the second start's answer
kept instead: the child is stopped and the meshes are solved in turn from that answer. It is
forked whether or not the second start has already ended, so the path never depends on the
load.

Convergence: the objectives of two consecutive tight (not relaxed) meshes differ by less than
`objective_rtol` (relative, |J| floored at OBJECTIVE_FLOOR), the last one's path error
(`MeshCheck.path_error`: by default the fine-sampled path-constraint violation, user units) is
<= `path_tol`, IPOPT succeeded on it and no problem check flags it.

The settings come from the caller (the problems' `SolverSettings`), typed by the
`RefinementSettings` protocol: the engine keeps no defaults of its own.
"""

from __future__ import annotations

import mmap
import time
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from worker.proc import ForkedCall

from .carry import CARRIED_PUSH, refines
from .guess import Guess
from .ipopt import (
    Cancelled,
    IpoptOptions,
    IterationInfo,
    NlpSolution,
    ProgressCallback,
    SolverStats,
)
from .pardiso import linear_solver
from .problem import OCP
from .refine import doubled_mesh, refined_mesh
from .result import Solution
from .solve import adopt, solve

# The second start's iteration bound: this many times the main solve's IPOPT iterations, at
# least SECOND_START_MIN_ITER (a main solve of a few iterations leaves the other start a fair
# chance), at most settings.max_iter. Measured on ergometer predictive first meshes (15-100
# intervals, 2026-12-18), the child took 0.4-1.4 times the main's iterations (default sprint:
# 275 against 43 + 622 of a guarded main); 2 is about what the old wall-time wait (as long
# again as the main solve) allowed on an unloaded machine.
SECOND_START_ITER_FACTOR = 2
SECOND_START_MIN_ITER = 50
# A child without an answer this long after the main solve ended is taken as hung (stopped,
# reported): max(HUNG_MIN_S, HUNG_FACTOR x the main solve's build + solve time). A safety
# stop only: a child within its iteration bound takes about the main solve's time.
HUNG_MIN_S = 300.0
HUNG_FACTOR = 10.0
WAIT_POLL_S = 0.5  # while waiting for a child: its answer polled, progress reported
OBJECTIVE_FLOOR = 1e-8  # absolute scale of the relative objective change for objectives near 0


class RefinementSettings(Protocol):
    """The settings `solve_refined` reads (worker.problems.contract.SolverSettings)."""

    scheme: str
    mesh: int
    refine: bool
    max_meshes: int
    objective_rtol: float
    path_tol: float
    tol: float
    constr_viol_tol: float
    max_iter: int
    max_cpu_time: float | None
    jit: bool
    warm_mu_init: float | None
    threads: int
    guard_inf_du: float | None
    guard_iterations: int
    guard_mu_max: float
    second_start: bool
    solve_ahead: bool  # the finest mesh on the second core (docstring)
    carry_multipliers: bool  # a refined mesh starts from the last one's multipliers too
    refinement: str  # "error": split intervals over defect_tol; "doubling": halve every one
    defect_tol: float  # accepted largest relative local error per interval (error refinement)
    max_intervals: int  # most intervals per phase a refined mesh may have
    n_meshes: int  # meshes of the sequence (1 when refine is off)

    def ipopt_extra_options(self) -> dict: ...  # further IPOPT options by name


@dataclass
class Stage:
    """The problem solved on one mesh."""

    ocp: OCP
    guess: Guess | None = None  # start of the first mesh (later meshes are warm-started)
    relaxed: bool = False  # looser band than the final one: not compared for convergence


@dataclass
class MeshCheck:
    """A problem's verdict on one mesh's solution (`RefinementHooks.check`)."""

    path_error: float  # compared with settings.path_tol
    flagged: bool = False  # a flagged mesh is not converged, whatever else holds
    record: dict = field(default_factory=dict)  # fields added to the mesh's record


class RefinementHooks:
    """The problem-specific parts of `solve_refined`. This base solves one fixed OCP on every
    mesh (nothing to relax), checks the fine-sampled path violation against path_tol, flags
    nothing and announces nothing. Problems override what they add (worker.problems.runner:
    loop-band continuation, loop error and work-energy audit, progress events)."""

    # report texts: the rule (formatted with the settings) and the reason when it holds
    rule = (
        "objective change < {objective_rtol} between consecutive tight-band meshes, "
        "fine-sampled path violation <= {path_tol}, IPOPT success"
    )
    converged_reason = "objective change and path violation within tolerance"
    # the same with error refinement: one mesh whose own error is within tolerance
    error_rule = (
        "largest relative local error <= {defect_tol} on a tight-band mesh, fine-sampled path "
        "violation <= {path_tol}, IPOPT success"
    )
    error_reason = "local error and path violation within tolerance"

    # one natural start (no second start): the first mesh's linear solver cannot pick another
    # optimum, so it may be PARDISO too (worker/ocp/pardiso.py)
    one_start = False

    def __init__(self, ocp: OCP | None = None, guess: Guess | None = None) -> None:
        self.ocp, self.guess = ocp, guess

    def rule_for(self, settings: RefinementSettings) -> str:
        """The convergence rule of `settings`' refinement, in words with its tolerances."""
        text = self.error_rule if settings.refinement == "error" else self.rule
        return text.format(
            objective_rtol=settings.objective_rtol,
            path_tol=settings.path_tol,
            defect_tol=settings.defect_tol,
        )

    def stage(self, relax: bool) -> Stage:
        """The problem of the next mesh. `relax`: this is the first of several meshes, which
        may use a looser band (the answer says whether it did)."""
        if self.ocp is None:
            raise TypeError("RefinementHooks needs an OCP, or a subclass must define stage()")
        return Stage(self.ocp, self.guess)

    def mesh(self, n: int) -> int | dict[str, int]:
        """Intervals of the mesh with `n` intervals: one number for every phase, or per phase."""
        return n

    def check(self, solution: Solution) -> MeshCheck:
        """Checks of the mesh just solved that enter the convergence rule."""
        return MeshCheck(solution.accuracy["max_path_violation"])

    def interval_errors(self, solution: Solution) -> dict[str, np.ndarray] | None:
        """Per phase and interval, an error of the problem's own in units of its tolerance
        (> 1: split the interval), besides the local error (error refinement); None: none."""
        return None

    def building(self, mesh_index: int, n_intervals: int) -> None:
        """Called before each mesh's NLP is built (a first build may compile C for a minute)."""

    def start(self, mesh_index: int, ocp: OCP, mesh, start: Guess | None) -> Guess | None:
        """The start of a mesh: by default `start` (the stage's guess on the first mesh, the
        previous mesh's solution after it); a problem may return a stored solution of the
        same NLP instead (Guess.nlp, worker/problems/store.py)."""
        return start

    def second_guess(self) -> Guess | None:
        """The perturbed start of the first mesh's second solve (None: no second start)."""
        return None

    def solved(self, mesh_index: int, solution: Solution, record: dict) -> None:
        """Called with each mesh's solution and its report record (as in `convergence`)
        before the convergence test (e.g. to keep it, or to publish a preliminary answer)."""


class IterationGuard:
    """Iteration callback part that stops a solve (False) once its rule `tripped` holds,
    remembering the iteration (`tripped_at`)."""

    tripped_at: int | None = None

    def tripped(self, info: IterationInfo) -> bool:
        raise NotImplementedError

    def __call__(self, info: IterationInfo) -> bool:
        """False (stop) once tripped."""
        if self.tripped(info):
            self.tripped_at = info.iteration
            return False
        return True

    def around(self, callback: ProgressCallback | None) -> ProgressCallback:
        """The guard first, then `callback` (if any)."""

        def both(info: IterationInfo):
            if not self(info):
                return False
            return callback(info) if callback is not None else None

        return both


class DualBlowupGuard(IterationGuard):
    """Stops once the dual infeasibility has stayed above `threshold` for `patience`
    consecutive iterations (settings.guard_inf_du and guard_iterations). Guards against a
    cold-start pathology of IPOPT's adaptive barrier on the thesis problems: the multipliers
    blow up and each iteration gets slow (ocp README)."""

    def __init__(self, threshold: float, patience: int) -> None:
        self.threshold, self.patience, self.run = threshold, patience, 0

    def tripped(self, info: IterationInfo) -> bool:
        self.run = self.run + 1 if info.inf_du > self.threshold else 0
        return self.run >= self.patience


def ipopt_options(
    settings: RefinementSettings, mesh_index: int, one_start: bool = False
) -> IpoptOptions:
    """IPOPT options of mesh `mesh_index`; the later meshes are warm-started
    (settings.warm_mu_init) and may use another linear solver (worker/ocp/pardiso.py), as
    may the first of a problem with one natural start (`RefinementHooks.one_start`)."""
    warm = mesh_index > 0
    return IpoptOptions(
        linear_solver=linear_solver(mesh_index, one_start),
        tol=settings.tol,
        constr_viol_tol=settings.constr_viol_tol,
        max_iter=settings.max_iter,
        max_cpu_time=settings.max_cpu_time,
        mu_init=settings.warm_mu_init if warm else None,
        extra=settings.ipopt_extra_options(),
    )


def solve_refined(
    problem: OCP | RefinementHooks,
    settings: RefinementSettings,
    guess: Guess | None = None,
    callback: ProgressCallback | None = None,
    saved_settings: dict | None = None,
) -> Solution:
    """Solve on settings.mesh, then refine with warm starts until the rule of the module
    docstring holds or settings.max_meshes meshes are solved. `problem`: an OCP (solved with
    `guess` on the first mesh) or the hooks of a problem. callback(IterationInfo) after every
    IPOPT iteration (and every WAIT_POLL_S while the first mesh waits for its second start,
    or a mesh for the child solving it ahead: the child's last iteration once it has one,
    else this process's last again); returning False or raising
    Cancelled stops the solve and raises Cancelled. saved_settings: stored with the solution
    (`Solution.settings`). Returns the last mesh's Solution with `convergence` = {converged,
    reason, meshes, t_total, rule}."""
    hooks = problem if isinstance(problem, RefinementHooks) else RefinementHooks(problem, guess)
    t_start = time.perf_counter()
    n_meshes = settings.n_meshes
    records: list[dict] = []
    prev: Solution | None = None
    prev_tight: Solution | None = None
    converged, reason = False, "max_meshes reached"
    by_error = settings.refinement == "error"
    next_mesh = None  # error refinement: the breakpoints the last solution asked for
    ahead: SolveAhead | None = None
    try:
        for k in range(n_meshes):
            t0 = time.perf_counter()
            stage = hooks.stage(relax=k == 0 and n_meshes > 1)
            t_model = time.perf_counter() - t0
            mesh = next_mesh if next_mesh is not None else hooks.mesh(settings.mesh * 2**k)
            n_int = {ph.name: _n_intervals(mesh, ph.name) for ph in stage.ocp.phases}
            hooks.building(k, sum(n_int.values()))
            start = _start_of(hooks, k, stage, mesh, prev, settings)
            stored = start is not None and start.nlp is not None
            second = None
            if k == 0 and settings.second_start and not stored:
                second = SecondStart(hooks, stage.ocp, mesh, settings, saved_settings)
            elif k == 0 and stored and SolveAhead.applies(settings):
                ahead = SolveAhead(hooks, settings, saved_settings)
            ahead_record, answer = None, None
            if ahead is not None and ahead.covers(k):
                answer, ahead_record = ahead.answer_of_mesh(k, callback)
            mesh_callback = callback
            if second is not None:
                mesh_callback = second.around(callback)
            elif ahead is not None and k < min(ahead.ks):
                mesh_callback = ahead.around(callback)
            try:
                if answer is not None:  # the child's: what solving it here would give
                    sol, sig = answer["solution"], answer["signature"]
                    solution = adopt(
                        stage.ocp, mesh, settings.scheme, sol, sig, saved_settings, jit=settings.jit
                    )
                    guard_note, t_lost = answer.get("guard"), 0.0  # the child's note
                else:
                    solution, guard_note, t_lost = _solve_guarded(
                        stage.ocp,
                        mesh,
                        start,
                        settings,
                        mesh_callback,
                        k,
                        saved_settings,
                        hooks.one_start,
                    )
                if solution.stats["cancelled"]:
                    n_it = solution.stats["iterations"]
                    raise Cancelled(f"cancelled on mesh {k} after {n_it} iterations")
                check = hooks.check(solution)

                extra = {"t_model": t_model, "t_lost": t_lost, "guard": guard_note}
                extra["solved_ahead"] = ahead_record
                extra["multipliers_carried"] = start is not None and start.coarser is not None
                previous = None if stage.relaxed else prev_tight
                change = _change(solution, previous)
                rec = _mesh_record(k, n_int, solution, check, change, stage.relaxed, None, extra)
                if second is not None:
                    # the first answer does not wait for the second start; it is replaced if
                    # the second start's is better
                    hooks.solved(k, solution, rec)
                    if second.call is not None and NextMeshAhead.applies(settings):
                        ahead = NextMeshAhead(
                            hooks, settings, saved_settings, solution, stage.relaxed, second.last
                        )
                        ahead.begin()
                    t_main = solution.stats["t_build"] + solution.stats["t_solve"] + t_lost
                    hung_s = max(HUNG_MIN_S, HUNG_FACTOR * t_main)
                    other = second.result(hung_s, ahead.progress if ahead is not None else None)
                    chosen, check, robust = _better_start(
                        hooks, solution, check, other, stage.ocp, mesh, settings
                    )
                    if chosen is not solution and ahead is not None:  # it refines the other
                        ahead.kill()
                        ahead = None
                    change = _change(chosen, previous)
                    rec = _mesh_record(
                        k, n_int, chosen, check, change, stage.relaxed, robust, extra
                    )
                    if chosen is not solution:
                        hooks.solved(k, chosen, rec)
                    solution = chosen
                else:
                    hooks.solved(k, solution, rec)
            finally:
                if second is not None:
                    second.kill()
            if ahead is not None and k == 0:
                ahead.begin()  # a first mesh that never iterated has not forked it yet
            records.append(rec)
            if _accepted(solution, check, change, stage.relaxed, settings):
                converged = True
                reason = hooks.error_reason if by_error else hooks.converged_reason
                break
            if by_error:
                next_mesh = _next_mesh(solution, settings, hooks)
            prev = solution
            if not stage.relaxed:
                prev_tight = solution
    finally:
        if ahead is not None:
            ahead.kill()
    solution.convergence = {
        "converged": converged,
        "reason": reason,
        "meshes": records,
        "t_total": time.perf_counter() - t_start,
        "rule": hooks.rule_for(settings),
        "refinement": settings.refinement,
    }
    return solution


def _accepted(
    solution: Solution,
    check: MeshCheck,
    change: float | None,
    relaxed: bool,
    settings: RefinementSettings,
) -> bool:
    """The convergence rule (module docstring): accurate by the refinement's own test (error:
    its largest local error; doubling: its objective change), within the path tolerance,
    solved, and not flagged by the problem's checks."""
    if settings.refinement == "error":
        accurate = not relaxed and solution.accuracy["max_defect"] <= settings.defect_tol
    else:
        accurate = change is not None and change < settings.objective_rtol
    return (
        accurate
        and check.path_error <= settings.path_tol
        and solution.stats["success"]
        and not check.flagged
    )


def _start_of(
    hooks: RefinementHooks,
    k: int,
    stage: Stage,
    mesh,
    prev: Solution | None,
    settings: RefinementSettings,
) -> Guess | None:
    """Mesh k's start: the stage's guess on the first mesh, else the last mesh's solution
    (with its multipliers carried when the mesh refines it), unless the problem's store
    holds a better one (`RefinementHooks.start`)."""
    start = stage.guess
    if prev is not None:
        carry = settings.carry_multipliers and refines(prev.breakpoints, mesh)
        start = prev.to_guess(carry=carry)
    return hooks.start(k, stage.ocp, mesh, start)


def _next_mesh(
    solution: Solution, settings: RefinementSettings, hooks: RefinementHooks
) -> dict[str, np.ndarray]:
    """Error refinement's next mesh: the intervals over tolerance split (local error over
    defect_tol, or what the problem adds), or every interval halved when none is (the mesh
    failed another check: loop error, a relaxed band)."""
    nodes = solution.breakpoints
    acc = solution.accuracy["per_phase"]
    over = {name: np.asarray(acc[name]["defect"]) / settings.defect_tol for name in nodes}
    for name, extra in (hooks.interval_errors(solution) or {}).items():
        over[name] = np.maximum(over[name], extra)
    refined = refined_mesh(nodes, over, settings.max_intervals)
    return refined if refined is not None else doubled_mesh(nodes, settings.max_intervals)


class SecondStart:
    """The first mesh solved from the problem's perturbed guess in a forked child (module
    docstring). Forked at the main solve's first iteration, once its NLP is built: the
    compiled objects are then in the cache, and the child loads them instead of compiling
    them a second time beside the parent."""

    def __init__(
        self,
        hooks: RefinementHooks,
        ocp: OCP,
        mesh,
        settings: RefinementSettings,
        saved: dict | None,
    ) -> None:
        self.hooks, self.ocp, self.mesh, self.settings, self.saved = (
            hooks,
            ocp,
            mesh,
            settings,
            saved,
        )
        self.call: ForkedCall | None = None
        self.started = False
        self.t_start = 0.0
        # the main solve's progress callback, its last report (repeated while waiting) and
        # its iterations (over both attempts of a guarded mesh, as the child's are counted)
        self.callback: ProgressCallback | None = None
        self.last: IterationInfo | None = None
        self.main_iterations = 0
        # shared with the child (an anonymous shared mapping survives the fork): [0] its
        # iteration bound, 0 until the main solve has ended; [1] its iterations so far
        self.shared = np.frombuffer(mmap.mmap(-1, 16), dtype=np.int64)

    def start(self) -> None:
        if self.started:
            return
        self.started = True
        guess = self.hooks.second_guess()
        if guess is not None:
            self.t_start = time.perf_counter()
            self.call = ForkedCall(lambda: self._solve(guess))

    def _solve(self, guess: Guess) -> dict:
        """The child's solve: stopped once past its bound (its IPOPT iterations, over both
        attempts of a guarded mesh, more than shared[0] once that is set)."""
        shared = self.shared

        def bounded(info: IterationInfo) -> bool:
            if info.iteration > 0:
                shared[1] += 1
            bound = int(shared[0])
            return not (bound and shared[1] > bound)

        sol, note, _ = _solve_guarded(
            self.ocp, self.mesh, guess, self.settings, bounded, 0, self.saved
        )
        if sol.stats["cancelled"]:  # past its bound: the parent reads nothing else
            return {"iterations_total": int(shared[1])}
        flagged = self.hooks.check(sol).flagged
        return {
            "objective": sol.objective,
            "ok": bool(sol.success and not flagged),
            "iterations_total": int(shared[1]),
            **SolveAhead.answer(sol, note),
        }

    def around(self, callback: ProgressCallback | None) -> ProgressCallback:
        self.callback = callback

        def cb(info: IterationInfo):
            self.start()
            self.last = info
            if info.iteration > 0:
                self.main_iterations += 1
            return callback(info) if callback is not None else None

        return cb

    def result(self, hung_s: float, shown: ChildProgress | None = None) -> dict | None:
        """The child's answer, once the main solve has ended (the child is started now if the
        main solve never iterated); None when the problem has no second guess. Its bound
        follows from the main solve's iterations (module docstring); a child past it, failed,
        or without an answer `hung_s` after this call is
        {"ok": False, "stopped": True, "reason": ...}. Meanwhile the main solve's last
        progress is repeated every WAIT_POLL_S, or the child refining the main answer's
        (`shown`): a cancel raised (or False returned) there raises Cancelled, and the
        caller kills the child."""
        self.start()
        if self.call is None:
            return None
        bound = min(
            self.settings.max_iter,
            max(SECOND_START_ITER_FACTOR * self.main_iterations, SECOND_START_MIN_ITER),
        )
        self.shared[0] = bound
        waited = _wait_reporting(
            self.call, self.callback, self.last, "the second start", hung_s, shown
        )
        if not waited:
            self.call.kill()
            why = f"no answer {hung_s:.0f} s (wall time) after the main solve: hung"
            return self._stopped(bound, why)
        try:
            out: dict = self.call.result()  # type: ignore[assignment]
        except RuntimeError as exc:  # the child failed (its exception, or it died)
            return self._stopped(bound, f"failed: {exc}")
        if out["iterations_total"] > bound:  # stopped there, or ended past it before it knew
            return self._stopped(bound, f"not done within {bound} iterations")
        return {**out, "stopped": False, "reason": None, "bound": bound}

    def _stopped(self, bound: int, reason: str) -> dict:
        return {
            "objective": None,
            "ok": False,
            "stopped": True,
            "reason": reason,
            "bound": bound,
            "iterations": None,
            "t": time.perf_counter() - self.t_start,
        }

    def kill(self) -> None:
        if self.call is not None:
            self.call.kill()


class ChildProgress:
    """A forked child's last IPOPT iteration, shared with its parent through an anonymous
    shared mapping (it survives the fork), so that the parent's progress reports follow the
    child's work while it waits. A sequence counter, odd while a report is written, keeps a
    read from mixing two reports."""

    FIELDS = ("iteration", "objective", "inf_pr", "inf_du", "mesh_index", "n_intervals")

    def __init__(self) -> None:
        self.values = np.frombuffer(mmap.mmap(-1, 8 * (1 + len(self.FIELDS))), dtype=np.float64)

    def write(self, info: IterationInfo) -> None:
        v = self.values
        v[0] += 1
        v[1:] = [getattr(info, name) for name in self.FIELDS]
        v[0] += 1

    def latest(self) -> IterationInfo | None:
        """The child's last report, None before its first (or while one is being written)."""
        seq, values = self.values[0], self.values[1:].copy()
        if seq == 0 or seq % 2 or self.values[0] != seq:
            return None
        it, obj, inf_pr, inf_du, k, n = values
        return IterationInfo(int(it), float(obj), float(inf_pr), float(inf_du), int(k), int(n))


class SolveAhead:
    """The finest mesh of a doubling sequence solved from its stored start in a forked child
    while this process solves the coarser meshes (module docstring, "Solved ahead"). Forked
    at the first mesh's first iteration, once its compiled objects are in the cache."""

    def __init__(
        self, hooks: RefinementHooks, settings: RefinementSettings, saved: dict | None
    ) -> None:
        self.hooks, self.settings, self.saved = hooks, settings, saved
        self.ks: tuple[int, ...] = (settings.n_meshes - 1,)  # the meshes it solves
        self.call: ForkedCall | None = None
        self.last: IterationInfo | None = None  # this process's last progress report
        self.progress = ChildProgress()  # the child's, reported while this process waits
        # once read: ({mesh: answer} or None, the child's failure or None, seconds waited)
        self.outcome: tuple[dict | None, str | None, float] | None = None

    unsolved = "not solved ahead"  # the record's reason for a mesh the child left out

    @staticmethod
    def applies(settings: RefinementSettings) -> bool:
        """Whether a sequence with a stored start on its first mesh solves its finest ahead."""
        doubling = settings.refinement == "doubling"
        return settings.solve_ahead and doubling and settings.n_meshes > 1

    def covers(self, k: int) -> bool:
        return k in self.ks

    def begin(self) -> None:
        if self.call is None:
            self.call = ForkedCall(self._solve)

    def around(self, callback: ProgressCallback | None) -> ProgressCallback:
        """`callback` of a coarser mesh; forks the child at the first report."""

        def cb(info: IterationInfo):
            self.begin()
            self.last = info
            return callback(info) if callback is not None else None

        return cb

    def _solve(self) -> dict | None:
        """The child: the finest mesh's problem from its stored start; None without one."""
        k, hooks, settings = self.ks[0], self.hooks, self.settings
        stage = hooks.stage(relax=False)
        mesh = hooks.mesh(settings.mesh * 2**k)
        start = hooks.start(k, stage.ocp, mesh, None)
        if start is None or start.nlp is None:
            return None
        sol, note, _ = _solve_guarded(
            stage.ocp, mesh, start, settings, self.progress.write, k, self.saved
        )
        return {k: self.answer(sol, note)}

    @staticmethod
    def answer(sol: Solution, note: str | None = None) -> dict:
        """What the child sends back: its IPOPT outcome, `_solve_guarded`'s note and, solved,
        its NLP solution (point, multipliers, objective, stats) for this process to adopt
        (`solve.adopt`)."""
        nlp = sol._nlp if sol.success else None
        solution = None
        if nlp is not None:
            stats = SolverStats(**sol.stats)
            solution = NlpSolution(nlp["w"], nlp["lam_x"], nlp["lam_g"], sol.objective, stats)
        return {
            "status": sol.stats["status"],
            "iterations": sol.stats["iterations"],
            "t": sol.stats["t_build"] + sol.stats["t_solve"],
            "solution": solution,
            "signature": nlp["signature"] if nlp is not None else None,
            "guard": note,
        }

    def _read(self, callback: ProgressCallback | None) -> tuple[dict | None, str | None, float]:
        """The child's outcome, waited for once. Meanwhile the child's progress (or this
        process's last report) is reported every WAIT_POLL_S; a cancel there raises Cancelled
        (the caller kills it)."""
        if self.outcome is None:
            self.begin()
            t = time.perf_counter()
            _wait_reporting(
                self.call, callback, self.last, "the mesh solved ahead", shown=self.progress
            )
            t_wait = time.perf_counter() - t
            try:
                self.outcome = (self.call.result(), None, t_wait)
            except RuntimeError as exc:  # the child failed (its exception, or it died)
                self.outcome = (None, f"failed: {exc}", t_wait)
        return self.outcome

    def answer_of_mesh(self, k: int, callback: ProgressCallback | None) -> tuple[dict | None, dict]:
        """(answer, record) of mesh k once the child has ended: its `answer` when it solved
        the mesh, else None (the mesh is then solved here)."""
        first_read = self.outcome is None
        answers, failure, t_wait = self._read(callback)
        record = {"t_wait": t_wait if first_read else 0.0, "used": False}
        if failure is not None:
            return None, {**record, "reason": failure}
        out = (answers or {}).get(k)
        if out is None:
            why = "no stored start for this mesh" if answers is None else self.unsolved
            return None, {**record, "reason": why}
        record.update(iterations=out["iterations"], t=out["t"], status=out["status"])
        if out["solution"] is None:
            return None, {**record, "reason": f"IPOPT: {out['status']}"}
        return out, {**record, "used": True, "reason": None}

    def kill(self) -> None:
        if self.call is not None:
            self.call.kill()


class NextMeshAhead(SolveAhead):
    """Doubling's refined meshes solved in turn in a forked child from the first mesh's main
    answer while this process waits for the second start (module docstring, "The next meshes
    solved ahead"), up to the mesh the rule accepts (or one IPOPT fails)."""

    unsolved = "not solved ahead (its sequence had ended)"

    def __init__(
        self,
        hooks: RefinementHooks,
        settings: RefinementSettings,
        saved: dict | None,
        first: Solution,
        first_relaxed: bool,
        last: IterationInfo | None,
    ) -> None:
        super().__init__(hooks, settings, saved)
        self.ks = tuple(range(1, settings.n_meshes))
        self.first, self.first_relaxed = first, first_relaxed
        self.last = last  # the first mesh's last report, repeated while waiting for the child

    def _solve(self) -> dict:
        """The child: meshes 1, 2, ... as the loop would solve them after keeping the main
        answer, each from the one before, until the loop's rule would stop."""
        hooks, settings = self.hooks, self.settings
        prev, previous = self.first, None if self.first_relaxed else self.first
        answers = {}
        for k in self.ks:
            stage = hooks.stage(relax=False)
            mesh = hooks.mesh(settings.mesh * 2**k)
            start = _start_of(hooks, k, stage, mesh, prev, settings)
            sol, note, _ = _solve_guarded(
                stage.ocp,
                mesh,
                start,
                settings,
                self.progress.write,
                k,
                self.saved,
                hooks.one_start,
            )
            answers[k] = self.answer(sol, note)
            check = hooks.check(sol)
            if not sol.success or _accepted(sol, check, _change(sol, previous), False, settings):
                break
            prev = previous = sol
        return answers


def _wait_reporting(
    call: ForkedCall,
    callback: ProgressCallback | None,
    last: IterationInfo | None,
    what: str,
    hung_s: float | None = None,
    shown: ChildProgress | None = None,
) -> bool:
    """Wait for a forked child, reporting progress every WAIT_POLL_S: the last report of the
    child solving meshes ahead (`shown`) once it has one, else `last` again (a cancel there
    raises Cancelled); False if it has no answer after hung_s (None: no limit)."""
    t = time.perf_counter()
    while not call.wait(WAIT_POLL_S):
        report = (shown.latest() if shown is not None else None) or last
        if callback is not None and report is not None and callback(report) is False:
            raise Cancelled(f"cancelled while waiting for {what}")
        if hung_s is not None and time.perf_counter() - t > hung_s:
            return False
    return True


def _better_start(
    hooks: RefinementHooks,
    solution: Solution,
    check: MeshCheck,
    other: dict | None,
    ocp: OCP,
    mesh,
    settings: RefinementSettings,
) -> tuple[Solution, MeshCheck, dict | None]:
    """Keep the better of the main solution and the second start's (module docstring); the
    second start's is adopted (`solve.adopt`): the child solved this very NLP."""
    if other is None:  # the problem has no second guess
        return solution, check, None
    first_ok = solution.success and not check.flagged
    a, b = solution.objective, other["objective"]
    use_second = other["ok"] and (not first_ok or b < a - 1e-9 * max(abs(a), 1.0))
    record = {
        "objectives": [a, b],
        "ok": [first_ok, other["ok"]],
        "iterations_second": other["iterations"],
        "t_second": other["t"],
        "iteration_bound": other["bound"],  # SECOND_START_ITER_FACTOR (module docstring)
        "stopped": other["stopped"],  # past its bound, failed or hung: `stop_reason`
        "stop_reason": other["reason"],
        "spread": abs(a - b) / max(abs(a), abs(b), OBJECTIVE_FLOOR) if b is not None else None,
        "chosen": 1 if use_second else 0,
    }
    if use_second:  # adopted, not re-solved: the child's answer is this NLP's (solve.adopt)
        answer, signature = other["solution"], other["signature"]
        solution = adopt(
            ocp, mesh, settings.scheme, answer, signature, solution.settings, jit=settings.jit
        )
        check = hooks.check(solution)
    return solution, check, record


def _change(solution: Solution, previous: Solution | None) -> float | None:
    """Relative objective change from the previous tight mesh (None: nothing to compare)."""
    if previous is None:
        return None
    return abs(solution.objective - previous.objective) / max(
        abs(solution.objective), OBJECTIVE_FLOOR
    )


def _mesh_record(
    k: int,
    n_int: dict,
    sol: Solution,
    chk: MeshCheck,
    change: float | None,
    relaxed: bool,
    robust: dict | None,
    extra: dict,
) -> dict:
    """One mesh's entry of the convergence report."""
    st = sol.stats
    return {
        "mesh_index": k,
        "n_intervals": n_int,
        "objective": sol.objective,
        "iterations": st["iterations"],
        "linear_solver": st.get("linear_solver", "mumps"),  # a child's, when adopted
        "status": st["status"],
        "success": st["success"],
        "max_defect": sol.accuracy["max_defect"],
        "max_path_violation": sol.accuracy["max_path_violation"],
        "objective_change": change,
        **chk.record,
        "t_build": st["t_build"] + extra["t_model"],
        "t_solve": st["t_solve"] + extra["t_lost"],  # a guarded mesh: both attempts
        "guard": extra["guard"],
        "relaxed": relaxed,
        "second_start": robust,
        "solved_ahead": extra.get("solved_ahead"),  # SolveAhead.start_of_mesh
        "multipliers_carried": extra.get("multipliers_carried", False),
    }


def _solve_guarded(
    ocp: OCP,
    mesh,
    start: Guess | None,
    settings: RefinementSettings,
    callback: ProgressCallback | None,
    k: int,
    saved_settings: dict | None,
    one_start: bool = False,
) -> tuple[Solution, str | None, float]:
    """Solve one mesh under the dual blow-up guard: (solution, note, seconds lost). A tripped
    guard re-solves from the same start with ipopt mu_max = settings.guard_mu_max. Not applied
    from the start because it changes the iteration path of healthy solves (ocp README).
    A PARDISO solve that fails or diverges (`PardisoDivergence`) is re-solved with MUMPS from
    the same start (pardiso.py). one_start: the problem has one natural start
    (`ipopt_options`)."""
    opts = ipopt_options(settings, k, one_start)
    if start is not None and start.nlp is not None:  # a stored solution with its multipliers
        opts = replace(opts, warm_start=True)
    elif start is not None and start.coarser is not None:  # multipliers carried onto this mesh
        opts = replace(opts, warm_start=True, warm_start_push=CARRIED_PUSH)
    common: dict = {
        "settings": saved_settings,
        "mesh_index": k,
        "map_mode": "thread" if settings.threads > 1 else "serial",
        "n_threads": settings.threads,
        "jit": settings.jit,
    }
    if opts.linear_solver != "pardiso":
        return _solve_under_guard(ocp, mesh, start, settings, opts, callback, common)
    watch = PardisoDivergence()
    solution, note, t_lost = _solve_under_guard(
        ocp, mesh, start, settings, opts, watch.around(callback), common
    )
    if solution.success or (solution.stats["cancelled"] and watch.tripped_at is None):
        return solution, note, t_lost  # solved, or cancelled by the caller
    st = solution.stats
    why = "diverged" if watch.tripped_at is not None else st["status"]
    fallback = f"PARDISO {why} after {st['iterations']} iterations; re-solved with MUMPS"
    t_lost += st["t_build"] + st["t_solve"]
    mumps = replace(opts, linear_solver="mumps")
    solution, again, t_again = _solve_under_guard(
        ocp, mesh, start, settings, mumps, callback, common
    )
    return solution, "; ".join(n for n in (note, fallback, again) if n), t_lost + t_again


class PardisoDivergence(IterationGuard):
    """Stops a PARDISO solve that had come within CLOSE of an optimum (primal and dual
    infeasibility both below it) once it is back above FAR_INF_PR primal infeasibility:
    PARDISO's inaccurate solves near an optimum sent one athlete's 200-interval mesh off with
    steps of norm 1e3-1e8 (ocp README, Findings). Of the healthy IPOPT logs of the sprint and
    the tracking fit measured, none did so; a cold path's primal infeasibility alone did (7e-5
    at a dual infeasibility of 4e6, then 8.3)."""

    CLOSE = 1e-3
    FAR_INF_PR = 1.0

    def __init__(self) -> None:
        self.best = float("inf")

    def tripped(self, info: IterationInfo) -> bool:
        self.best = min(self.best, max(info.inf_pr, info.inf_du))
        return self.best < self.CLOSE and info.inf_pr > self.FAR_INF_PR


def _solve_under_guard(
    ocp: OCP,
    mesh,
    start: Guess | None,
    settings: RefinementSettings,
    opts: IpoptOptions,
    callback: ProgressCallback | None,
    common: dict,
) -> tuple[Solution, str | None, float]:
    """`_solve_guarded`'s dual blow-up guard around one solve with `opts`."""
    if settings.guard_inf_du is None:
        return solve(ocp, mesh, settings.scheme, start, opts, callback, **common), None, 0.0
    guard = DualBlowupGuard(settings.guard_inf_du, settings.guard_iterations)
    solution = solve(ocp, mesh, settings.scheme, start, opts, guard.around(callback), **common)
    if guard.tripped_at is None:
        return solution, None, 0.0
    note = (
        f"dual infeasibility > {settings.guard_inf_du:g} for {settings.guard_iterations} "
        f"iterations (stopped at iteration {guard.tripped_at}); re-solved with mu_max "
        f"{settings.guard_mu_max:g}"
    )
    t_lost = solution.stats["t_build"] + solution.stats["t_solve"]
    retry = replace(opts, extra={**opts.extra, "mu_max": settings.guard_mu_max})
    return solve(ocp, mesh, settings.scheme, start, retry, callback, **common), note, t_lost


def _n_intervals(mesh, name: str) -> int:
    if isinstance(mesh, dict):
        v = mesh[name]
        return int(v) if np.isscalar(v) else len(v) - 1
    return int(mesh)


__all__ = [
    "OBJECTIVE_FLOOR",
    "DualBlowupGuard",
    "MeshCheck",
    "RefinementHooks",
    "RefinementSettings",
    "SolveAhead",
    "Stage",
    "ipopt_options",
    "solve_refined",
]
