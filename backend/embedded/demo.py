"""Demo data for a fresh embedded install: a team, a coach, an athlete and a trial."""

from __future__ import annotations

import secrets
import shutil
import tempfile
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.auth.users import create_user, get_or_create_team
from backend.db.models import (
    Athlete,
    Role,
    Sex,
    Team,
    TrainingSession,
    Trial,
    TrialKind,
    User,
)

DEMO_EMAIL = "coach@demo.startlab"


def credentials_file(data_dir: Path) -> Path:
    return data_dir / "demo-credentials.txt"


def seed_demo_if_empty(
    db: Session, data_dir: Path, files_dir: Path | None = None
) -> tuple[str, str] | None:
    """Create the demo team when the database has no team; return (email, password) if made.

    With `files_dir`, the demo trial gets a synthetic multi-device recording set (the same
    generator as `startlab synth`), imported through the normal upload path.
    """
    if (db.scalar(select(func.count()).select_from(Team)) or 0) > 0:
        return None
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
        notes="Demo athlete created by `startlab up` on an empty database.",
    )
    db.add(athlete)
    db.flush()
    session = TrainingSession(team_id=team.id, athlete_id=athlete.id, location="Demo velodrome")
    db.add(session)
    db.flush()
    trial = Trial(
        team_id=team.id,
        session_id=session.id,
        athlete_id=athlete.id,
        kind=TrialKind.track_standing_start,
        label="Demo standing start (synthetic)",
    )
    db.add(trial)
    db.flush()
    if files_dir is not None:
        import_synthetic_trial(db, coach, trial, files_dir)
    path = credentials_file(data_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"{DEMO_EMAIL}\n{password}\n")
    path.chmod(0o600)
    return DEMO_EMAIL, password


def read_demo_credentials(data_dir: Path) -> tuple[str, str] | None:
    path = credentials_file(data_dir)
    if not path.exists():
        return None
    lines = path.read_text().split()
    return (lines[0], lines[1]) if len(lines) >= 2 else None


def import_synthetic_trial(
    db: Session, user: User, trial: Trial, files_dir: Path, seed: int = 0
) -> int:
    """Generate a synthetic track trial and import each device file; returns files imported."""
    from backend.ingest.synth import write_synthetic_trial
    from backend.recordings.service import import_recording
    from backend.storage import spool_upload

    tmp = Path(tempfile.mkdtemp(prefix="startlab-demo-"))
    try:
        write_synthetic_trial(tmp, seed=seed, scenario="track")
        count = 0
        for path in sorted(tmp.glob("*.csv")):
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
            )
            count += 1
        return count
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
