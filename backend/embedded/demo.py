"""Demo data for a fresh embedded install, so a newcomer who logs in sees the whole story at
once: a team, a coach, an athlete, a synchronised standing start on the track and a
synchronised ergometer sprint (StartLab's synthetic multi-device trials, imported through the
normal upload path), and simulations of them queued on the first start (a tracking fit of the
ergometer sprint and a predictive sprint: small meshes, seconds each) whose results and
comparison are on the dashboard within a minute."""

from __future__ import annotations

import secrets
import shutil
import tempfile
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.auth.users import create_user, get_or_create_team
from backend.db.models import Athlete, Job, Role, Sex, Team, Trial, TrialKind, User
from backend.settings import Settings
from backend.trials.service import create_session, create_trial

DEMO_EMAIL = "coach@demo.startlab"
# the ergometer trial's devices: the ones a thesis-style lab has (crank IMU, instrumented
# cranks with reed switch, goniometers)
ERGOMETER_DEVICES = ("crank_imu", "crank_pm", "goniometer")
DEMO_SOLVER = {"mesh": 15, "max_meshes": 2, "jit": False}  # seconds in CasADi's VM
DEMO_JOBS = (
    ("ergometer-tracking", "ergometer", {"duration": 1.0, "solver": DEMO_SOLVER}),
    ("ergometer-predictive", None, {"duration": 1.0, "solver": DEMO_SOLVER}),
)


def credentials_file(data_dir: Path) -> Path:
    return data_dir / "demo-credentials.txt"


def seed_demo_if_empty(db: Session, settings: Settings) -> list[int]:
    """Create the demo team when the database has no team; the ids of the demo jobs queued
    (to send once the broker is up), [] when there was a team already."""
    if (db.scalar(select(func.count()).select_from(Team)) or 0) > 0:
        return []
    team = get_or_create_team(db, "Demo Team")
    password = secrets.token_urlsafe(9)
    coach = create_user(db, team, DEMO_EMAIL, password, name="Demo Coach", role=Role.admin)
    # Anthropometrics of an elite male sprinter (assumed; the thesis does not give Cyclist X's).
    athlete = Athlete(
        team_id=team.id,
        name="Demo Sprinter",
        sex=Sex.male,
        height_m=1.80,
        mass_kg=85.0,
        segments={},
        strength={},
        notes="Demo athlete created by `startlab up` on an empty database.",
    )
    db.add(athlete)
    db.flush()
    session = create_session(db, coach, athlete.id, location="Demo velodrome and lab")
    track = create_trial(
        db, coach, session.id, TrialKind.track_standing_start, "Demo standing start (synthetic)"
    )
    ergometer = create_trial(
        db, coach, session.id, TrialKind.ergometer_seated, "Demo ergometer sprint (synthetic)"
    )
    import_synthetic_trial(db, coach, track, settings.files_dir, scenario="track")
    import_synthetic_trial(
        db, coach, ergometer, settings.files_dir, scenario="ergometer", devices=ERGOMETER_DEVICES
    )
    trials = {"track": track, "ergometer": ergometer}
    for trial in trials.values():
        _synchronise(db, trial, settings)
    jobs = _queue_demo_jobs(db, coach, athlete, trials, settings)
    path = credentials_file(settings.data_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"{DEMO_EMAIL}\n{password}\n")
    path.chmod(0o600)
    return [j.id for j in jobs]


def _synchronise(db: Session, trial: Trial, settings: Settings) -> None:
    from backend.sync.service import synchronise_trial

    synchronise_trial(db, trial, settings.files_dir)
    db.flush()


def _queue_demo_jobs(
    db: Session, user: User, athlete: Athlete, trials: dict[str, Trial], settings: Settings
) -> list[Job]:
    """The demo simulations as job rows (queued; their messages go out with the broker)."""
    from backend.jobs import service
    from backend.jobs.schemas import JOB_IN

    runnable = []
    for kind, trial_key, job_settings in DEMO_JOBS:
        trial = trials.get(trial_key) if trial_key else None
        body = JOB_IN.validate_python(
            {
                "kind": kind,
                "athlete_id": athlete.id,
                "trial_id": trial.id if trial else None,
                "settings": job_settings,
            }
        )
        _, rows = service.create_rows(db, user, service.prepare(db, user, body, settings))
        runnable += rows
    return runnable


def send_demo_jobs(settings: Settings, job_ids: list[int]) -> None:
    """Hand the demo jobs to the (now running) broker."""
    from backend.taskqueue import make_celery, send_group

    if job_ids:
        app = make_celery(settings)
        try:
            send_group(app, job_ids, settings.queue)
        finally:
            app.close()


def read_demo_credentials(data_dir: Path) -> tuple[str, str] | None:
    path = credentials_file(data_dir)
    if not path.exists():
        return None
    lines = path.read_text().split()
    return (lines[0], lines[1]) if len(lines) >= 2 else None


def import_synthetic_trial(
    db: Session,
    user: User,
    trial: Trial,
    files_dir: Path,
    seed: int = 0,
    scenario: str = "track",
    devices: tuple[str, ...] | None = None,
) -> int:
    """Generate a synthetic trial and import each device file; returns files imported."""
    from backend.ingest.synth import write_synthetic_trial
    from backend.recordings.parse import parse_here
    from backend.recordings.service import import_recording
    from backend.storage import spool_upload

    tmp = Path(tempfile.mkdtemp(prefix="startlab-demo-"))
    try:
        write_synthetic_trial(tmp, seed=seed, scenario=scenario, devices=devices)
        count = 0
        for path in sorted(p for p in tmp.iterdir() if p.suffix in (".csv", ".trc")):
            with path.open("rb") as fh:
                upload = spool_upload(fh, files_dir, 1 << 30, path.name, "text/csv")
            import_recording(
                db,
                user=user,
                trial=trial,
                upload=upload,
                device_kind=None,
                files_dir=files_dir,
                max_bytes=1 << 30,
                parse=parse_here,  # StartLab's own small synthetic files: no child needed
            )
            count += 1
        return count
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
