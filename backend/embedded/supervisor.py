"""`startlab up`: migrate, seed, and run embedded Redis + Celery worker + uvicorn as children.

Children run in their own sessions (so a terminal Ctrl-C reaches only this supervisor, which
then stops them in order) and with PR_SET_PDEATHSIG, so even a SIGKILLed supervisor leaves
no orphans. A pid lock and the redis socket are removed on exit; stale ones (from a crash)
are detected by pid liveness and removed on the next start.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from backend.db.engine import session_scope
from backend.db.migrate import upgrade
from backend.embedded.demo import read_demo_credentials, seed_demo_if_empty, send_demo_jobs
from backend.embedded.redis import redis_command, wait_until_ready
from backend.settings import Settings
from worker.proc import die_with_parent as _die_with_parent
from worker.proc import pid_alive as _pid_alive


class StartupError(RuntimeError):
    """`startlab up` cannot start; the message says what to do."""


def _port_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    stop_signal: int = signal.SIGTERM


@dataclass
class Supervisor:
    settings: Settings
    host: str = "127.0.0.1"
    port: int = 8000
    out: object = sys.stdout
    children: list[Child] = field(default_factory=list)
    _locked: bool = False

    @property
    def lock_file(self) -> Path:
        return self.settings.run_dir / "startlab.pid"

    def say(self, msg: str) -> None:
        print(msg, file=self.out, flush=True)  # type: ignore[arg-type]

    # -- lifecycle ---------------------------------------------------------------------------
    def acquire_lock(self) -> None:
        run = self.settings.run_dir
        run.mkdir(parents=True, exist_ok=True)
        if self.lock_file.exists():
            try:
                pid = int(self.lock_file.read_text().strip() or "0")
            except ValueError:
                pid = 0
            if pid and pid != os.getpid() and _pid_alive(pid):
                raise StartupError(
                    f"StartLab is already running from {self.settings.data_dir} (pid {pid}). "
                    "Stop it first (Ctrl-C in its terminal), or use another DATA_DIR."
                )
            self.say(f"removing stale lock from a previous run (pid {pid or '?'})")
        # Stale socket from a crash: no live owner holds the lock, so nobody uses it.
        if self.settings.redis_socket.exists():
            self.settings.redis_socket.unlink()
        self.lock_file.write_text(str(os.getpid()))
        self._locked = True

    def release_lock(self) -> None:
        if not self._locked:
            return
        self._locked = False
        for path in (self.settings.redis_socket, self.lock_file):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()

    def child_env(self) -> dict[str, str]:
        # Children derive the same URLs from the same environment + DATA_DIR (the embedded
        # default stays "embedded" in them, with the socket and SQLite file under DATA_DIR).
        env = dict(os.environ)
        env.update(
            DATA_DIR=str(self.settings.data_dir),
            STARTLAB_QUEUE=self.settings.queue,
            OMP_NUM_THREADS="1",
            PYTHONUNBUFFERED="1",
        )
        return env

    def spawn(
        self, name: str, cmd: list[str], log: Path, stop_signal: int = signal.SIGTERM
    ) -> Child:
        log.parent.mkdir(parents=True, exist_ok=True)
        fh = open(log, "ab")  # noqa: SIM115 - handed to the child for its lifetime
        proc = subprocess.Popen(
            cmd,
            env=self.child_env(),
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )
        fh.close()
        child = Child(name, proc, stop_signal)
        self.children.append(child)
        return child

    def stop_children(self, timeout: float = 20.0) -> None:
        for child in reversed(self.children):  # uvicorn, then worker, then redis
            if child.proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.proc.pid, child.stop_signal)
            deadline = time.monotonic() + timeout
            while child.proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
            if child.proc.poll() is None:
                self.say(f"{child.name} did not stop in {timeout:.0f} s; killing it")
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(child.proc.pid, signal.SIGKILL)
                child.proc.wait()
            # The process group may hold grandchildren (Celery pool processes): end them too.
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(child.proc.pid, signal.SIGKILL)
        self.children.clear()

    def wait_healthy(self, timeout: float = 90.0) -> dict:
        url = f"http://{self.host}:{self.port}/api/health"
        deadline = time.monotonic() + timeout
        last: object = None
        while time.monotonic() < deadline:
            for child in self.children:
                if child.proc.poll() is not None:
                    raise StartupError(
                        f"{child.name} exited with code {child.proc.returncode} during start-up; "
                        f"see {self.settings.run_dir / 'logs' / (child.name + '.log')}"
                    )
            try:
                r = httpx.get(url, timeout=5)
                last = r.json()
                if r.status_code == 200:
                    return r.json()
            except (httpx.HTTPError, ValueError) as exc:
                last = exc
            time.sleep(0.25)
        raise StartupError(f"StartLab did not become healthy within {timeout:.0f} s: {last}")

    def start(self) -> dict:
        s = self.settings
        s.check()
        if not _port_free(self.host, self.port):
            raise StartupError(
                f"port {self.port} on {self.host} is in use; choose another with --port"
            )
        self.acquire_lock()
        self.say(f"data directory: {s.data_dir}")
        upgrade(s.effective_database_url)
        with session_scope(s.effective_database_url) as db:
            demo_jobs = seed_demo_if_empty(db, s)
        logs = s.run_dir / "logs"
        if s.uses_embedded_redis:
            redis = self.spawn(
                "redis", redis_command(s.redis_socket, s.data_dir / "redis"), logs / "redis.log"
            )
            wait_until_ready(s.redis_socket, redis.proc)
        send_demo_jobs(s, demo_jobs)  # the worker picks them up as it starts
        py = sys.executable
        self.spawn(
            "worker",
            [
                py,
                "-m",
                "celery",
                "-A",
                "worker.celery_app:celery_app",
                "worker",
                "-Q",
                s.queue,
                "-n",
                f"startlab-{s.queue}@%h",
                "-c",
                str(s.worker_concurrency),
                "--pool",
                "prefork",
                "-l",
                "INFO",
                "--without-gossip",
                "--without-mingle",
            ],
            logs / "worker.log",
        )
        self.spawn(
            "api",
            [
                py,
                "-m",
                "uvicorn",
                "backend.app:create_app",
                "--factory",
                "--host",
                self.host,
                "--port",
                str(self.port),
                "--log-level",
                "info",
            ],
            logs / "api.log",
        )
        return self.wait_healthy()

    def run(self) -> int:
        def _on_signal(signum: int, _frame: object) -> None:
            raise KeyboardInterrupt

        # Explicit for SIGINT too: a process started in the background of a non-interactive
        # shell inherits SIGINT as ignored, and Ctrl-C / `kill -INT` must still stop it.
        signal.signal(signal.SIGINT, _on_signal)
        signal.signal(signal.SIGTERM, _on_signal)
        signal.signal(signal.SIGHUP, _on_signal)
        code = 0
        try:
            self.start()
            host = f"[{self.host}]" if ":" in self.host else self.host
            self.say(f"StartLab is up: http://{host}:{self.port}/  (API docs at /docs)")
            creds = read_demo_credentials(self.settings.data_dir)
            if creds:
                self.say(f"demo coach login: {creds[0]} / {creds[1]}")
            self.say(f"logs: {self.settings.run_dir / 'logs'}   stop with Ctrl-C")
            while True:
                for child in self.children:
                    if child.proc.poll() is not None:
                        raise StartupError(
                            f"{child.name} exited unexpectedly with code {child.proc.returncode}"
                        )
                time.sleep(0.5)
        except KeyboardInterrupt:
            self.say("stopping StartLab …")
        except StartupError as exc:
            self.say(f"error: {exc}")
            code = 1
        finally:
            self.stop_children()
            self.release_lock()
        self.say("stopped")
        return code
