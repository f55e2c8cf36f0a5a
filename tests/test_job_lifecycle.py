"""Every change of a job's status goes through backend/jobs/lifecycle.py: a state machine with
the allowed transitions, compare-and-swap on the row, one status event per change."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from backend.db.engine import session_scope
from backend.db.models import Job, JobEvent, JobStatus
from backend.jobs import lifecycle
from tests.conftest import REPO

Q, R, S, F, C = (JobStatus[n] for n in ("queued", "running", "succeeded", "failed", "cancelled"))


def _status_writes(path: Path) -> list[int]:
    """Lines of `path` that set a `status` attribute, pass status= to a constructor or to
    .values(...) of an UPDATE."""
    tree = ast.parse(path.read_text())
    hits = []
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, ast.AugAssign | ast.AnnAssign):
            targets = [node.target]
        hits += [t.lineno for t in targets if isinstance(t, ast.Attribute) and t.attr == "status"]
        if isinstance(node, ast.Call):
            name = getattr(node.func, "attr", getattr(node.func, "id", ""))
            if name in ("Job", "values") and any(k.arg == "status" for k in node.keywords):
                hits.append(node.lineno)
    return hits


def test_no_module_outside_the_lifecycle_writes_a_job_status():
    offenders = {}
    for package in ("backend", "worker"):
        for path in sorted((REPO / package).rglob("*.py")):
            if path == REPO / "backend/jobs/lifecycle.py":
                continue
            if lines := _status_writes(path):
                offenders[str(path.relative_to(REPO))] = lines
    assert offenders == {}
    assert _status_writes(REPO / "backend/jobs/lifecycle.py")  # the scan sees real writes


def test_the_transition_table():
    assert lifecycle.allowed(Q, R) and lifecycle.allowed(R, R)  # claim, takeover
    assert all(lifecycle.allowed(R, t) for t in (S, F, C))
    assert lifecycle.allowed(Q, C) and lifecycle.allowed(Q, F)
    assert not lifecycle.allowed(Q, S)  # never succeeded without running
    for done in (S, F, C):  # terminal is terminal
        assert not any(lifecycle.allowed(done, t) for t in JobStatus)


def _job(db, team_id: int) -> Job:  # noqa: ANN001
    return lifecycle.create(db, team_id=team_id, created_by=None, kind="nlp-demo", settings={})


def test_an_illegal_transition_raises_and_changes_nothing(coach, deployment):
    with session_scope(deployment.effective_database_url) as db:
        job = _job(db, coach.team_id)
        with pytest.raises(lifecycle.IllegalTransition, match="queued -> succeeded"):
            lifecycle.transition(db, job, S)
        assert lifecycle.transition(db, job, C, error="cancelled by request")
        with pytest.raises(lifecycle.IllegalTransition):
            lifecycle.transition(db, job, R)
        jid = job.id
    with session_scope(deployment.effective_database_url) as db:
        job = db.get(Job, jid)
        assert job.status is C and job.error == "cancelled by request" and job.finished_at
        events = [e.data for e in db.query(JobEvent).filter_by(job_id=jid).order_by(JobEvent.id)]
        assert events == [
            {"status": "queued"},
            {"status": "cancelled", "error": "cancelled by request"},
        ]


def test_two_processes_cannot_both_make_one_transition(coach, deployment):
    """Two sessions hold the same queued row; both try to cancel/claim it: one wins, the
    other's compare-and-swap finds the row changed and reports False."""
    url = deployment.effective_database_url
    with session_scope(url) as db:
        jid = _job(db, coach.team_id).id
    with session_scope(url) as a, session_scope(url) as b:
        ja, jb = a.get(Job, jid), b.get(Job, jid)
        assert lifecycle.transition(a, ja, R, values={"worker": "a:1"})
        a.commit()
        assert not lifecycle.transition(b, jb, C, where=(Job.status == Q,))
    with session_scope(url) as db:
        job = db.get(Job, jid)
        assert job.status is R and job.worker == "a:1"
        assert [e.data["status"] for e in db.query(JobEvent).filter_by(job_id=jid)] == [
            "queued",
            "running",
        ]
