"""The `startlab` command line."""

from __future__ import annotations

import getpass
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from backend.settings import SettingsError, get_settings

app = typer.Typer(
    help="StartLab: sprint-cycling trials and optimal-control simulations.", no_args_is_help=True
)
db_app = typer.Typer(help="Database migrations.", no_args_is_help=True)
user_app = typer.Typer(help="Coaches and admins.", no_args_is_help=True)
token_app = typer.Typer(help="API tokens for scripts.", no_args_is_help=True)
app.add_typer(db_app, name="db")
app.add_typer(user_app, name="user")
app.add_typer(token_app, name="token")
model_app = typer.Typer(
    help="Cyclist + bicycle models (thesis Ch. 3, App. A).", no_args_is_help=True
)
app.add_typer(model_app, name="model")


def _settings():
    settings = get_settings()
    try:
        settings.check()
    except SettingsError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    # the embedded SQLite file, uploads and results live here: a first command creates it
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    return settings


@app.command()
def up(
    host: Annotated[str, typer.Option(help="interface to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="HTTP port")] = 8000,
) -> None:
    """Start StartLab: migrate, embedded Redis (default), one worker, the web server."""
    from backend.embedded.supervisor import Supervisor

    raise typer.Exit(Supervisor(_settings(), host=host, port=port).run())


@app.command()
def serve(
    host: Annotated[str, typer.Option()] = "127.0.0.1",
    port: Annotated[int, typer.Option()] = 8000,
) -> None:
    """Run only the web server (deployments that run workers and Redis separately)."""
    import uvicorn

    from backend.app import create_app
    from backend.db.migrate import SchemaOutdated

    try:
        uvicorn.run(create_app(_settings()), host=host, port=port)
    except SchemaOutdated as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc


@app.command()
def worker(
    concurrency: Annotated[int | None, typer.Option(help="solver processes")] = None,
) -> None:
    """Run a Celery worker for this deployment's queue."""
    settings = _settings()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from worker.celery_app import celery_app

    celery_app.worker_main(
        [
            "worker",
            "-Q",
            settings.queue,
            "-n",
            f"startlab-{settings.queue}@%h",
            "-c",
            str(concurrency or settings.worker_concurrency),
            "-l",
            "INFO",
            "--without-gossip",
            "--without-mingle",
        ]
    )


@db_app.command("upgrade")
def db_upgrade(revision: str = "head") -> None:
    """Migrate the database to REVISION (default: the newest)."""
    from backend.db.migrate import current_revision, upgrade

    url = _settings().effective_database_url
    upgrade(url, revision)
    typer.echo(f"database at revision {current_revision(url)}")


@db_app.command("downgrade")
def db_downgrade(revision: str) -> None:
    """Migrate the database down to REVISION ('base' empties it)."""
    from backend.db.migrate import current_revision, downgrade

    url = _settings().effective_database_url
    downgrade(url, revision)
    typer.echo(f"database at revision {current_revision(url) or '(empty)'}")


@db_app.command("current")
def db_current() -> None:
    """Print the database's revision and the code's head revision."""
    from backend.db.migrate import current_revision, head_revision

    url = _settings().effective_database_url
    typer.echo(f"database: {current_revision(url) or '(empty)'}   code: {head_revision()}")


@user_app.command("create")
def user_create(
    email: Annotated[str, typer.Option(help="login email")],
    team: Annotated[str, typer.Option(help="team name (created if new)")],
    name: Annotated[str, typer.Option()] = "",
    role: Annotated[str, typer.Option(help="coach or admin")] = "coach",
    password: Annotated[
        str | None, typer.Option(help="omit to be prompted; or set STARTLAB_PASSWORD")
    ] = None,
) -> None:
    """Create a coach or admin in TEAM."""
    from backend.auth.users import create_user, get_or_create_team
    from backend.db.engine import session_scope
    from backend.db.migrate import ensure_schema
    from backend.db.models import Role

    settings = _settings()
    if role not in {r.value for r in Role}:
        typer.echo(f"error: role must be one of {[r.value for r in Role]}", err=True)
        raise typer.Exit(2)
    password = password or os.environ.get("STARTLAB_PASSWORD")
    if not password:
        if not sys.stdin.isatty():
            typer.echo("error: give --password or STARTLAB_PASSWORD", err=True)
            raise typer.Exit(2)
        password = getpass.getpass("password: ")
    url = settings.effective_database_url
    ensure_schema(url, auto_upgrade=settings.mode == "embedded")
    try:
        with session_scope(url) as db:
            user = create_user(db, get_or_create_team(db, team), email, password, name, Role(role))
            typer.echo(f"created {user.role.value} {user.email} in team {team!r} (id {user.id})")
    except ValueError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc


@token_app.command("create")
def token_create(
    email: Annotated[str, typer.Option(help="the user the token acts as")],
    name: Annotated[str, typer.Option(help="what the token is for")] = "script",
) -> None:
    """Issue an API token (printed once) for scripts: send it as 'Authorization: Bearer …'."""
    from sqlalchemy import select

    from backend.auth.tokens import issue_token
    from backend.db.engine import session_scope
    from backend.db.models import TokenKind, User

    settings = _settings()
    with session_scope(settings.effective_database_url) as db:
        user = db.scalar(select(User).where(User.email == email.strip().lower()))
        if user is None:
            typer.echo(f"error: no user {email}", err=True)
            raise typer.Exit(2)
        token, _ = issue_token(db, user, TokenKind.api, settings.secret_key, name=name)
    typer.echo(token)


def _print_report(header: str, report) -> None:  # noqa: ANN001 - backend.transfer.Report
    typer.echo(header)
    for table, n in report.rows.items():
        typer.echo(f"  {table:<18} {n:>8} rows")
    typer.echo(f"  {'files':<18} {report.files:>8} ({report.bytes:,} bytes)")


def _transfer(settings, run):  # noqa: ANN001, ANN202 - Settings, () -> backend.transfer.Report
    """`run()` on an up-to-date schema; a refusal (schema, archive, names) exits 2 with why."""
    from backend.db.migrate import SchemaOutdated, ensure_schema
    from backend.transfer import TransferError

    try:
        ensure_schema(settings.effective_database_url, auto_upgrade=settings.mode == "embedded")
        return run()
    except (SchemaOutdated, TransferError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc


@app.command("export")
def export_cmd(
    file: Annotated[Path, typer.Argument(help="the archive to write (a .zip file)")],
    team: Annotated[str, typer.Option(help="team name, or its numeric id")],
) -> None:
    """Write one team (users, athletes, trials, raw uploads, streams, jobs, results) to an
    archive that `startlab import` reads into any deployment. API tokens are not included."""
    from backend.transfer import export_team

    settings = _settings()
    report = _transfer(settings, lambda: export_team(settings, team, file))
    _print_report(
        f"exported team {report.team!r} (id {report.team_id}) to {file} "
        f"(database revision {report.revision})",
        report,
    )


@app.command("import")
def import_cmd(
    file: Annotated[Path, typer.Argument(help="an archive written by `startlab export`")],
    team_name: Annotated[
        str | None, typer.Option(help="import the team under this name (its own is taken)")
    ] = None,
) -> None:
    """Read a team archive into this deployment as a new team (new ids), all or nothing.
    Jobs that were queued or running at export are imported as failed."""
    from backend.transfer import RUNNING_ERROR, import_team

    settings = _settings()
    if not file.is_file():
        typer.echo(f"error: {file} not found", err=True)
        raise typer.Exit(2)
    report = _transfer(settings, lambda: import_team(settings, file, team_name))
    _print_report(
        f"imported team {report.team!r} as id {report.team_id} from {file} "
        f"(written at database revision {report.revision})",
        report,
    )
    if report.failed_jobs:
        ids = ", ".join(map(str, report.failed_jobs))
        typer.echo(f"  jobs {ids} were queued or running at export: now failed ({RUNNING_ERROR!r})")


@model_app.command("show")
def model_show(
    name: Annotated[str, typer.Argument(help="ergometer | ergometer-free | track | track-gate")],
    athlete: Annotated[
        Path | None, typer.Option(help="athlete JSON/YAML (see worker/sim/show.py)")
    ] = None,
    png: Annotated[Path | None, typer.Option(help="where to write the stick figure")] = None,
) -> None:
    """Print a model's parameter table and write a PNG of it in its default pose."""
    from worker.sim.models import MODEL_NAMES
    from worker.sim.show import show_model

    if name not in MODEL_NAMES:
        typer.echo(f"error: unknown model {name!r}; choose one of {list(MODEL_NAMES)}", err=True)
        raise typer.Exit(2)
    if athlete is not None and not athlete.is_file():
        typer.echo(f"error: athlete file {athlete} not found", err=True)
        raise typer.Exit(2)
    out = png or Path(f"model-{name}.png")
    try:
        typer.echo(show_model(name, athlete, out))
    except (ValueError, KeyError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    typer.echo(f"figure written to {out}")


PROBLEMS = ("ergometer-predictive", "ergometer-tracking", "standing-start")


@app.command()
def view(
    jobs: Annotated[list[int], typer.Argument(help="result(s) to show; the first one leads")],
    port: Annotated[int, typer.Option(help="port on 127.0.0.1")] = 8090,
    align: Annotated[str, typer.Option(help="ghost at the same 'time' or 'crank' angle")] = "time",
) -> None:
    """Open a live 3D viewer (viser, on 127.0.0.1) of results, with toggles for the measured
    ghost, joint torques as arcs and pedal force vectors."""
    from sqlalchemy import select

    from backend.db.engine import session_scope
    from backend.db.models import Job, Result
    from backend.viewer.live import serve
    from backend.viewer.service import NoPoints, View, figures

    settings = _settings()
    folders = []
    with session_scope(settings.effective_database_url) as db:
        for job_id in jobs:
            result = db.scalar(select(Result).where(Result.job_id == job_id))
            if result is None or not result.storage_path:
                typer.echo(f"error: job {job_id} has no stored result", err=True)
                raise typer.Exit(2)
            folders.append(
                (settings.files_dir / result.storage_path, f"#{job_id} {db.get(Job, job_id).kind}")
            )
    (folder, name), others = folders[0], tuple(folders[1:])
    try:
        figs = figures(
            View(folder, name, others, ghost=True, align="crank" if align == "crank" else "time")
        )
    except NoPoints as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    serve(figs, port)


@app.command()
def solve(
    problem: Annotated[str, typer.Argument(help=" | ".join(PROBLEMS))],
    athlete: Annotated[Path | None, typer.Option(help="athlete JSON/YAML")] = None,
    trial: Annotated[
        Path | None,
        typer.Option(
            help="measured trial for tracking: CSV/Parquet/JSON with t, crank, "
            "crank_torque, hip, knee, ankle (s, rad, N m)"
        ),
    ] = None,
    mesh: Annotated[int | None, typer.Option(help="intervals of the first mesh")] = None,
    out: Annotated[Path, typer.Option(help="result directory")] = Path("out"),
) -> None:
    """Solve one of the thesis's optimal-control problems and print its summary."""
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    if problem not in PROBLEMS:
        typer.echo(f"error: problem must be one of {', '.join(PROBLEMS)}", err=True)
        raise typer.Exit(2)
    for f in (athlete, trial):
        if f is not None and not f.is_file():
            typer.echo(f"error: {f} not found", err=True)
            raise typer.Exit(2)
    from worker.problems.entry import solve_command

    console = Console(stderr=True)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%  {task.fields[info]}"),
        TimeElapsedColumn(),
        console=console,
    ) as bar:
        task = bar.add_task(problem, total=100, info="building")

        def progress(info: dict) -> None:
            text = (
                f"mesh {info.get('mesh_step', 0)}  building ({info.get('n_intervals')} intervals)"
                if info.get("stage") == "building"
                else f"mesh {info.get('mesh_step', 0)}  it {info.get('iteration', 0)}  "
                f"J {info.get('objective', float('nan')):.5g}  "
                f"inf {info.get('inf_pr', float('nan')):.1e}"
            )
            bar.update(task, completed=float(info.get("percent") or 0.0), info=text)

        try:
            summary = solve_command(problem, athlete, trial, mesh, out, progress)
        except ValueError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from exc
        bar.update(task, completed=100)
    table = Table(
        title=f"{problem}: {'converged' if summary.get('converged') else 'NOT converged'}"
    )
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for key, value in summary.items():
        if isinstance(value, dict | list) and key not in ("parameters", "mesh"):
            continue
        table.add_row(key, f"{value:.6g}" if isinstance(value, float) else str(value))
    Console().print(table)
    if not summary.get("success"):
        raise typer.Exit(1)


@app.command()
def synth(
    out: Annotated[Path, typer.Argument(help="directory to write the trial into")],
    scenario: Annotated[str, typer.Option(help="track | ergometer")] = "track",
    seed: Annotated[int, typer.Option(help="random seed (same seed, same files)")] = 0,
    duration: Annotated[float, typer.Option(help="trial length, s")] = 12.0,
) -> None:
    """Write a realistic synthetic multi-device trial (device files + ground truth)."""
    from backend.ingest.synth import SCENARIOS, write_synthetic_trial

    if scenario not in SCENARIOS:
        typer.echo(f"error: scenario must be one of {sorted(SCENARIOS)}", err=True)
        raise typer.Exit(2)
    truth = write_synthetic_trial(out, seed=seed, duration_s=duration, scenario=scenario)
    files = sorted(p.name for p in out.iterdir() if p.is_file())
    typer.echo(f"wrote {len(files)} files to {out} (ground truth: {truth.name})")
    for name in files:
        typer.echo(f"  {name}")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
