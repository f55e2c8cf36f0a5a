"""Faults: no job or upload is lost or run twice while workers die and Redis and PostgreSQL
restart (issue 18, item 6).

    .venv/bin/python bench/bench_faults.py [--jobs 24] [--uploads 12] [--worker-kills 6]
        [--redis-restarts 2] [--postgres-restarts 2] [--redis-persistence none|aof]

Starts its own PostgreSQL cluster and Redis server on free ports in a temporary folder (so it
may restart them without touching the machine's), then StartLab's API and two workers against
them. Client threads submit solver jobs (IPOPT on a chained Rosenbrock NLP of a few seconds,
every tenth a 1 s ergometer sprint on 15 + 30 intervals) and upload real recordings from
../shared/data/real/ through the HTTP API, retrying as a client would (jobs with an
idempotency key, uploads answered 409 once stored), while a fault thread kills a worker's
whole process group (SIGKILL, restarted a second later), restarts Redis (with
`--redis-persistence none` its queue is lost, as on a Redis that keeps nothing on disk) and
crashes PostgreSQL (`pg_ctl stop -m immediate`, then start). Then it waits until every
accepted job has ended and audits the database and the files:

- lost: a job accepted but not ended, or ended `succeeded` without its result row and folder;
  an upload accepted but without its row, its raw file or with other bytes (sha256)
- duplicated: two rows for one idempotency key or one (trial, sha256); a job run again while
  the worker of its previous attempt was alive (a worker the script did not kill)
"""

from __future__ import annotations

import argparse
import hashlib
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[1]
REAL = REPO.parent / "shared" / "data" / "real"
# readable recordings of several formats (each to its own trial)
UPLOADS = [
    "fitparse/garmin-edge-820-bike.fit",
    "fitparse/sample-activity-indoor-trainer.fit",
    "goldencheetah/Garmin830_with_Stages.fit",
    "goldencheetah/activity_769724425.tcx",
    "goldencheetah/wattbike_20110430.txt",
    "joule/A112008A.srm",
    "wilkinson-sprint-variance/2020_12_11_10_53_01.csv",
    "wilkinson-vantage-com/hoods_1_Left.pose",
]
PASSWORD = "faults-bench-password-1"
RETRY_FOR_S = 180.0  # a client keeps retrying a submission this long


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pg_bin(name: str) -> str:
    found = sorted(Path("/usr/lib/postgresql").glob(f"*/bin/{name}"))
    return str(found[-1]) if found else (shutil.which(name) or name)


def _as_postgres(cmd: list[str]) -> list[str]:
    # initdb and postgres refuse to run as root
    return ["runuser", "-u", "postgres", "--", *cmd] if os.geteuid() == 0 else cmd


class Postgres:
    """A private cluster, so crashing it harms nobody else."""

    def __init__(self, root: Path) -> None:
        self.dir, self.port = root / "pg", free_port()
        self.dir.mkdir()
        if os.geteuid() == 0:
            shutil.chown(self.dir, "postgres")
        subprocess.run(
            _as_postgres([_pg_bin("initdb"), "-D", str(self.dir), "-A", "trust", "-U", "postgres"]),
            check=True,
            capture_output=True,
        )
        self.start()
        self.url = f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/postgres"

    def _ctl(self, *args: str) -> None:
        opts = f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1"
        cmd = [_pg_bin("pg_ctl"), "-D", str(self.dir), "-o", opts, "-l", str(self.dir / "log")]
        subprocess.run(_as_postgres([*cmd, *args]), check=True, capture_output=True)

    def start(self) -> None:
        self._ctl("-w", "start")

    def crash(self) -> None:
        self._ctl("-m", "immediate", "stop")

    def stop(self) -> None:
        self._ctl("-m", "fast", "stop")


class Redis:
    def __init__(self, root: Path, persistence: str) -> None:
        self.dir, self.port, self.persistence = root / "redis", free_port(), persistence
        self.dir.mkdir()
        self.url = f"redis://127.0.0.1:{self.port}/0"
        self.proc: subprocess.Popen | None = None
        self.start()

    def start(self) -> None:
        aof = (
            ["--appendonly", "yes", "--appendfsync", "always"] if self.persistence == "aof" else []
        )
        self.proc = subprocess.Popen(
            ["redis-server", "--port", str(self.port), "--bind", "127.0.0.1", "--save", "", "--dir"]
            + [str(self.dir), *aof],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), 0.2).close()
                return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError("redis-server did not start")

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()  # a crash, not a shutdown: no final save
            self.proc.wait(10)


def _group_pids(pgid: int) -> set[int]:
    pids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:
            pids.add(int(stat.parent.name))
    return pids


class StartLab:
    """The API and two workers against the private PostgreSQL and Redis."""

    def __init__(self, root: Path, db_url: str, redis_url: str) -> None:
        self.root, self.port = root, free_port()
        self.env = {
            **os.environ,
            "DATABASE_URL": db_url,
            "REDIS_URL": redis_url,
            "DATA_DIR": str(root / "data"),
            "STARTLAB_ENV": "dev",
            "STARTLAB_QUEUE": "faults",
            "JOB_STALE_AFTER_S": "10",
            "JOB_HEARTBEAT_S": "0.5",
            "STARTLAB_JIT": "0",
            "OMP_NUM_THREADS": "1",
            "PYTHONUNBUFFERED": "1",
        }
        self.killed_pids: set[int] = set()
        self._cli("db", "upgrade")
        self._cli("user", "create", "--email", "coach@faults.test", "--team", "faults")
        self.api = self._spawn("api", "serve", "--port", str(self.port))
        self.workers = [self._spawn(f"worker{i}", "worker") for i in range(2)]
        self.base = f"http://127.0.0.1:{self.port}"

    def _cli(self, *args: str) -> None:
        env = {**self.env, "STARTLAB_PASSWORD": PASSWORD}
        cmd = [sys.executable, "-m", "backend.cli", *args]
        subprocess.run(cmd, env=env, cwd=REPO, check=True, capture_output=True)

    def _spawn(self, name: str, *args: str) -> subprocess.Popen:
        log = open(self.root / f"{name}.log", "ab")  # noqa: SIM115 - the child keeps it
        return subprocess.Popen(
            [sys.executable, "-m", "backend.cli", *args],
            env=self.env,
            cwd=REPO,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def kill_worker(self, i: int) -> None:
        pgid = self.workers[i].pid
        self.killed_pids |= _group_pids(pgid)
        os.killpg(pgid, signal.SIGKILL)
        self.workers[i].wait(10)
        time.sleep(1.0)
        self.workers[i] = self._spawn(f"worker{i}", "worker")

    def stop(self) -> None:
        for proc in [self.api, *self.workers]:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in [self.api, *self.workers]:
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)


@dataclass
class Tally:
    attempted: int = 0
    accepted: dict[str, object] = field(default_factory=dict)  # key -> job id / (trial, sha)
    not_accepted: list[str] = field(default_factory=list)
    answers: Counter = field(default_factory=Counter)  # HTTP statuses and transport errors
    lock: threading.Lock = field(default_factory=threading.Lock)

    def seen(self, what: str) -> None:
        with self.lock:
            self.answers[what] += 1


class Client:
    """A coach's script: retries what did not get an answer, as a careful client does."""

    def __init__(self, base: str) -> None:
        self.http = httpx.Client(base_url=base, timeout=30)
        token = self._retry(
            lambda: self.http.post(
                "/api/auth/login", json={"email": "coach@faults.test", "password": PASSWORD}
            ),
            Tally(),
            ok=(200,),
        ).json()["access_token"]
        self.http.headers["Authorization"] = f"Bearer {token}"

    def _retry(self, call, tally: Tally, ok=(200, 201, 202)) -> httpx.Response:  # noqa: ANN001
        deadline, pause = time.monotonic() + RETRY_FOR_S, 0.2
        while True:
            try:
                r = call()
                tally.seen(str(r.status_code))
                if r.status_code in ok or (r.status_code < 500 and r.status_code != 429):
                    return r
            except httpx.TransportError as exc:
                tally.seen(type(exc).__name__)
            if time.monotonic() > deadline:
                raise TimeoutError("no answer")
            time.sleep(pause)
            pause = min(2.0, pause * 1.5)

    def create(self, path: str, body: dict, tally: Tally) -> int:
        r = self._retry(lambda: self.http.post(path, json=body), tally)
        r.raise_for_status()
        return r.json()["id"]


def job_body(i: int) -> dict:
    key = f"faults-job-{i}"
    if i % 10 == 9:
        settings = {
            "duration": 1.0,
            "guess_final_angle": 4.0,
            "solver": {"mesh": 15, "max_meshes": 2},
        }
        return {"kind": "ergometer-predictive", "settings": settings, "idempotency_key": key}
    size = 200 + 100 * (i % 8)  # 2-6 s of IPOPT each
    return {"kind": "nlp-demo", "settings": {"size": size}, "idempotency_key": key}


def submit_jobs(client: Client, n: int, pace_s: float, tally: Tally) -> None:
    for i in range(n):
        body = job_body(i)
        tally.attempted += 1
        try:
            r = client._retry(lambda b=body: client.http.post("/api/jobs", json=b), tally)
        except TimeoutError:
            tally.not_accepted.append(body["idempotency_key"])
            continue
        if r.status_code in (200, 202):
            tally.accepted[body["idempotency_key"]] = r.json()["id"]
        else:
            tally.not_accepted.append(f"{body['idempotency_key']}: {r.status_code} {r.text[:200]}")
        time.sleep(pace_s)


def upload_files(client: Client, trials: list[int], pace_s: float, tally: Tally) -> None:
    for i, trial in enumerate(trials):
        path = REAL / UPLOADS[i % len(UPLOADS)]
        data = path.read_bytes()
        sha = hashlib.sha256(data).hexdigest()
        tally.attempted += 1

        def post(trial: int = trial, path: Path = path, data: bytes = data) -> httpx.Response:
            files = {"file": (path.name, data, "application/octet-stream")}
            return client.http.post(f"/api/trials/{trial}/recordings", files=files)

        try:
            r = client._retry(post, tally, ok=(201, 409))
        except TimeoutError:
            tally.not_accepted.append(path.name)
            continue
        if r.status_code in (201, 409):  # 409: an earlier try stored it
            tally.accepted[f"{trial}:{path.name}"] = (trial, sha)
        else:
            tally.not_accepted.append(f"{path.name}: {r.status_code} {r.text[:200]}")
        time.sleep(pace_s)


def inject_faults(lab: StartLab, pg: Postgres, redis: Redis, plan: list[str], every_s: float,
                  done: list[str]) -> None:  # fmt: skip
    rng = random.Random(18)
    for fault in plan:
        time.sleep(every_s)
        if fault == "worker":
            lab.kill_worker(rng.randrange(len(lab.workers)))
        elif fault == "redis":
            redis.stop()
            time.sleep(1.0)
            redis.start()
        elif fault == "postgres":
            pg.crash()
            time.sleep(1.0)
            pg.start()
        done.append(fault)


def fault_plan(kills: int, redis: int, postgres: int) -> list[str]:
    """Spread the restarts among the worker kills."""
    plan = ["worker"] * kills
    for k, fault in enumerate(["redis"] * redis + ["postgres"] * postgres):
        plan.insert(min(len(plan), 1 + 2 * k), fault)
    return plan


@dataclass
class Audit:
    jobs: Counter = field(default_factory=Counter)
    uploads: Counter = field(default_factory=Counter)
    failures: list[str] = field(default_factory=list)
    lost: list[str] = field(default_factory=list)
    duplicated: list[str] = field(default_factory=list)


def audit(db_url: str, files_dir: Path, jobs: Tally, uploads: Tally, killed: set[int]) -> Audit:
    import sqlalchemy as sa

    from backend.db.models import Job, JobEvent, Recording, Result, Stream

    out = Audit()
    engine = sa.create_engine(db_url)
    with engine.connect() as c:
        for key, job_id in jobs.accepted.items():
            rows = c.execute(sa.select(Job).where(Job.idempotency_key == key)).all()
            if len(rows) > 1:
                out.duplicated.append(f"{key}: {len(rows)} job rows")
            job = c.execute(sa.select(Job).where(Job.id == job_id)).one_or_none()
            if job is None:
                out.lost.append(f"job {job_id} ({key}): no row")
                continue
            out.jobs[job.status.value] += 1
            if not job.status.terminal:
                out.lost.append(f"job {job_id} ({key}): still {job.status.value}")
            elif job.status.value == "failed":
                out.failures.append(f"job {job_id}: {job.error}")
            elif job.status.value == "succeeded":
                res = c.execute(sa.select(Result).where(Result.job_id == job_id)).all()
                if len(res) != 1:
                    out.lost.append(f"job {job_id}: succeeded with {len(res)} results")
                elif res[0].storage_path and not (files_dir / res[0].storage_path).is_dir():
                    out.lost.append(f"job {job_id}: result folder missing")
            events = c.execute(
                sa.select(JobEvent.data)
                .where(JobEvent.job_id == job_id, JobEvent.kind == "status")
                .order_by(JobEvent.id)
            ).scalars()
            events = list(events)
            runs = [e for e in events if e.get("status") == "running"]
            for prev, nxt in zip(runs, runs[1:], strict=False):
                pid = int(str(prev.get("worker", ":0")).rpartition(":")[2] or 0)
                if pid not in killed:
                    out.duplicated.append(
                        f"job {job_id}: attempt {nxt.get('attempt')} while {prev.get('worker')} "
                        "(not killed) held attempt "
                        f"{prev.get('attempt')}"
                    )
            if sum(e.get("status") == "succeeded" for e in events) > 1:
                out.duplicated.append(f"job {job_id}: succeeded twice")
        for key, (trial, sha) in uploads.accepted.items():
            rows = c.execute(
                sa.select(Recording).where(Recording.trial_id == trial, Recording.sha256 == sha)
            ).all()
            if not rows:
                out.lost.append(f"upload {key}: no recording row")
                continue
            if len(rows) > 1:
                out.duplicated.append(f"upload {key}: {len(rows)} rows")
            raw = files_dir / rows[0].storage_path
            if not raw.is_file() or hashlib.sha256(raw.read_bytes()).hexdigest() != sha:
                out.lost.append(f"upload {key}: raw file missing or changed")
                continue
            n = c.execute(
                sa.select(sa.func.count()).where(Stream.recording_id == rows[0].id)
            ).scalar_one()
            out.uploads["stored" if n else "stored, no streams"] += 1
    engine.dispose()
    return out


def wait_ended(db_url: str, ids: list[int], timeout_s: float) -> None:
    import sqlalchemy as sa

    from backend.db.models import Job, JobStatus

    engine = sa.create_engine(db_url)
    terminal = [s for s in JobStatus if s.terminal]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with engine.connect() as c:
                left = c.execute(
                    sa.select(sa.func.count()).where(Job.id.in_(ids), Job.status.not_in(terminal))
                ).scalar_one()
        except sa.exc.OperationalError:
            left = -1
        if left == 0:
            break
        time.sleep(1.0)
    engine.dispose()


@dataclass
class Report:
    faults: Counter
    jobs: Tally
    uploads: Tally
    audit: Audit
    wall_s: float

    def lines(self) -> list[str]:
        a, j, u = self.audit, self.jobs, self.uploads
        return [
            "faults injected: "
            + ", ".join(f"{k} {v}" for k, v in self.faults.items())
            + f"  ({sum(self.faults.values())} in all)",
            f"jobs: attempted {j.attempted}, accepted {len(j.accepted)}, "
            f"not accepted {len(j.not_accepted)}, "
            + ", ".join(f"{k} {v}" for k, v in sorted(a.jobs.items())),
            f"uploads: attempted {u.attempted}, accepted {len(u.accepted)}, "
            f"not accepted {len(u.not_accepted)}, "
            + ", ".join(f"{k} {v}" for k, v in sorted(a.uploads.items())),
            f"failed with a reason: {len(a.failures)}",
            *(f"  {f}" for f in a.failures),
            f"lost: {len(a.lost)}",
            *(f"  {x}" for x in a.lost),
            f"duplicated: {len(a.duplicated)}",
            *(f"  {x}" for x in a.duplicated),
            "answers seen by the clients: "
            + ", ".join(f"{k} {v}" for k, v in sorted((j.answers + u.answers).items())),
            f"wall {self.wall_s:.0f} s",
        ]


def run(jobs: int, uploads: int, plan: list[str], every_s: float, persistence: str,
        keep: Path | None = None) -> Report:  # fmt: skip
    t0 = time.monotonic()
    root = Path(tempfile.mkdtemp(prefix="startlab-faults-"))
    if os.geteuid() == 0:
        os.chmod(root, 0o755)  # the postgres user reaches its cluster below
    pg = Postgres(root)
    redis = Redis(root, persistence)
    lab = StartLab(root, pg.url, redis.url)
    try:
        client = Client(lab.base)
        setup = Tally()
        athlete = client.create(
            "/api/athletes",
            {"name": "Faults", "sex": "male", "height_m": 1.8, "mass_kg": 85.0},
            setup,
        )
        session = client.create("/api/sessions", {"athlete_id": athlete}, setup)
        trials = [
            client.create(
                "/api/trials",
                {"session_id": session, "kind": "ergometer_seated", "label": f"upload {i}"},
                setup,
            )
            for i in range(uploads)
        ]
        job_tally, upload_tally, done = Tally(), Tally(), []
        pace = every_s * (len(plan) + 1) / max(jobs, 1)
        threads = [
            threading.Thread(target=submit_jobs, args=(client, jobs, pace, job_tally)),
            threading.Thread(
                target=upload_files,
                args=(client, trials, every_s * (len(plan) + 1) / max(uploads, 1), upload_tally),
            ),
            threading.Thread(target=inject_faults, args=(lab, pg, redis, plan, every_s, done)),
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wait_ended(pg.url, list(job_tally.accepted.values()), timeout_s=240)
        result = audit(pg.url, root / "data" / "files", job_tally, upload_tally, lab.killed_pids)
        return Report(Counter(done), job_tally, upload_tally, result, time.monotonic() - t0)
    finally:
        lab.stop()
        redis.stop()
        pg.stop()
        if keep is None:
            shutil.rmtree(root, ignore_errors=True)
        else:
            shutil.copytree(root, keep, dirs_exist_ok=True, ignore=shutil.ignore_patterns("pg"))
            shutil.rmtree(root, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=24)
    ap.add_argument("--uploads", type=int, default=12)
    ap.add_argument("--worker-kills", type=int, default=6)
    ap.add_argument("--redis-restarts", type=int, default=2)
    ap.add_argument("--postgres-restarts", type=int, default=2)
    ap.add_argument("--every", type=float, default=6.0, help="seconds between faults")
    ap.add_argument("--redis-persistence", choices=["none", "aof"], default="none")
    ap.add_argument("--keep", type=Path, help="copy the logs and files here")
    args = ap.parse_args()
    plan = fault_plan(args.worker_kills, args.redis_restarts, args.postgres_restarts)
    report = run(args.jobs, args.uploads, plan, args.every, args.redis_persistence, args.keep)
    print("\n".join(report.lines()))
    sys.exit(1 if report.audit.lost or report.audit.duplicated else 0)


if __name__ == "__main__":
    main()
