"""The API process's memory while it takes large uploads (issue 18, item 4).

For each checkout given (default: this repository) the bench starts that code's API alone
(`python -m backend.cli serve` on a free port, a temporary DATA_DIR, embedded SQLite), creates
a coach and a trial, uploads one ~200 MB goniometer CSV (a StartLab schema, docs/csv-schemas.md)
and then four others at once, and prints the API process's resident memory (VmRSS) before,
at its peak during and after each phase, with the peak of the processes it started (where the
parse runs when it is isolated). Sampled every 10 ms from /proc; VmHWM is the kernel's own
high-water mark of the API process.

    .venv/bin/python bench/bench_upload_memory.py --checkout /tmp/old_upload --checkout .
    .venv/bin/python bench/bench_upload_memory.py --size-mb 60 --concurrent 2   # quicker
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

REPO = Path(__file__).resolve().parents[1]
EMAIL, PASSWORD = "coach@bench.startlab", "seven horses on a velodrome"
ATHLETE = {"name": "Bench Rider", "sex": "male", "height_m": 1.8, "mass_kg": 80.0}
JOINTS = ("right_hip", "left_hip", "right_knee", "left_knee", "right_ankle", "left_ankle")
RATE_HZ = 2000.0
BYTES_PER_ROW = 71  # of the body written below, measured: sizes the file before writing it


def goniometer_body(size_mb: float, seed: int = 0) -> bytes:
    """Header row and data rows of a goniometer/1 CSV of about `size_mb` MB: time at 2 kHz,
    six goniometer channels in volts and a crank accelerometer in g, 4–5 decimals as a DAQ
    export writes them."""
    n = int(size_mb * 1e6 / BYTES_PER_ROW)
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE_HZ
    phase = 2 * np.pi * 1.8 * t
    cols = {"time_s": t}
    for i, _ in enumerate(JOINTS):
        wave = 0.4 * np.sin(phase + i) + rng.normal(0, 0.002, n)
        cols[f"gonio_{i + 1}_V"] = np.round(wave, 4)
    for k, ax in enumerate("xyz"):
        cols[f"accel_{ax}_g"] = np.round(np.cos(phase + k) + rng.normal(0, 0.01, n), 3)
    sink = pa.BufferOutputStream()
    options = pacsv.WriteOptions(quoting_style="none", quoting_header="none")
    pacsv.write_csv(pa.table(cols), sink, options)
    return sink.getvalue().to_pybytes()


def write_goniometer_csv(path: Path, body: bytes, label: str) -> Path:
    """One upload: the schema and metadata lines (the label makes each file's bytes, and so
    its sha256, its own) then `body`."""
    jmap = ";".join(f"gonio_{i + 1}={j}" for i, j in enumerate(JOINTS))
    head = f"# startlab-schema: goniometer/1\n# device: bench {label}\n# joint_map: {jmap}\n"
    with path.open("wb") as out:
        out.write(head.encode())
        out.write(body)
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def vm_status(pid: int) -> dict[str, float]:
    """VmRSS and VmHWM of a process, MB (0 when it has gone)."""
    out = {"VmRSS": 0.0, "VmHWM": 0.0}
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            key = line.split(":", 1)[0]
            if key in out:
                out[key] = int(line.split()[1]) / 1024
    except (FileNotFoundError, ProcessLookupError):
        pass
    return out


def descendants(pid: int) -> list[int]:
    """Every process below `pid`, from the kernel's children lists (cheaper than a scan of
    /proc, which at 100 scans a second would slow the parse it measures)."""
    out, todo = [], [pid]
    while todo:
        parent = todo.pop()
        for task in Path(f"/proc/{parent}/task").glob("*"):
            try:
                kids = [int(c) for c in (task / "children").read_text().split()]
            except (FileNotFoundError, ProcessLookupError, ValueError):
                continue
            out += kids
            todo += kids
    return out


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system) of `pid` and every process below it, including the children
    they have reaped (a finished parse is counted in its forkserver's cutime/cstime)."""
    tick, total = os.sysconf("SC_CLK_TCK"), 0
    for proc in [pid, *descendants(pid)]:
        try:
            fields = Path(f"/proc/{proc}/stat").read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        total += sum(int(f) for f in fields[11:15])  # utime stime cutime cstime
    return total / tick


def children_rss_mb(pid: int) -> float:
    """Total resident memory of every process below `pid` (a parse's child, if any)."""
    return sum(vm_status(child)["VmRSS"] for child in descendants(pid))


@dataclass
class Sampler:
    """Polls the API's VmRSS and its children's RSS every 10 ms on a thread."""

    pid: int
    api_peak: float = 0.0
    children_peak: float = 0.0
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def __enter__(self) -> Sampler:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        assert self._thread is not None
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.api_peak = max(self.api_peak, vm_status(self.pid)["VmRSS"])
            self.children_peak = max(self.children_peak, children_rss_mb(self.pid))
            self._stop.wait(0.01)


class Api:
    """One checkout's API on a fresh DATA_DIR (embedded SQLite, no broker needed)."""

    def __init__(self, checkout: Path, data_dir: Path) -> None:
        self.checkout = checkout
        self.env = {
            k: v
            for k, v in os.environ.items()
            if k not in {"DATABASE_URL", "REDIS_URL", "STARTLAB_ENV", "SECRET_KEY"}
        }
        self.env.update(
            DATA_DIR=str(data_dir),
            PYTHONPATH=str(checkout),
            PYTHONUNBUFFERED="1",
            STARTLAB_PASSWORD=PASSWORD,
            OMP_NUM_THREADS="1",
        )
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}/"
        self.log = (data_dir.parent / "api.log").open("wb")
        self.proc: subprocess.Popen | None = None

    def cli(self, *args: str) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "backend.cli", *args]
        return subprocess.Popen(
            cmd, cwd=self.checkout, env=self.env, stdout=self.log, stderr=subprocess.STDOUT
        )

    def start(self) -> None:
        user = ("user", "create", "--email", EMAIL, "--team", "Bench Team", "--role", "admin")
        if self.cli(*user).wait(120) != 0:
            raise RuntimeError(f"user create failed:\n{self.log_tail()}")
        self.proc = self.cli("serve", "--port", str(self.port))
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the API exited:\n{self.log_tail()}")
            try:
                httpx.get(self.url + "api/health", timeout=2)
                return
            except httpx.HTTPError:
                time.sleep(0.2)
        raise TimeoutError("the API did not answer")

    def log_tail(self) -> str:
        self.log.flush()
        return Path(self.log.name).read_text(errors="replace")[-3000:]

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()

    def login(self) -> dict[str, str]:
        body = {"email": EMAIL, "password": PASSWORD}
        token = httpx.post(self.url + "api/auth/login", json=body, timeout=30)
        return {"Authorization": f"Bearer {token.json()['access_token']}"}

    def trial(self, auth: dict[str, str]) -> int:
        with httpx.Client(base_url=self.url, headers=auth, timeout=30) as c:
            aid = c.post("api/athletes", json=ATHLETE).json()["id"]
            sid = c.post("api/sessions", json={"athlete_id": aid}).json()["id"]
            body = {"session_id": sid, "kind": "ergometer_seated", "label": "bench"}
            return c.post("api/trials", json=body).json()["id"]


def post_file(url: str, auth: dict[str, str], trial_id: int, path: Path) -> tuple[int, float]:
    """Upload one file streamed from disk; (status, seconds)."""
    t0 = time.perf_counter()
    with path.open("rb") as fh, httpx.Client(timeout=900) as c:
        files = {"file": (path.name, fh, "text/csv")}
        r = c.post(f"{url}api/trials/{trial_id}/recordings", headers=auth, files=files)
    if r.status_code != 201:
        print(f"    {path.name}: {r.status_code} {r.text[:300]}")
    return r.status_code, time.perf_counter() - t0


@dataclass
class Phase:
    name: str
    before: float
    peak: float
    after: float
    hwm: float
    children_peak: float
    children_after: float
    cpu_s: float
    seconds: list[float]
    statuses: list[int]


def settle(pid: int, seconds: float = 3.0) -> float:
    """VmRSS once the request is answered and its garbage collected (a few seconds later)."""
    time.sleep(seconds)
    return vm_status(pid)["VmRSS"]


def phase(api: Api, auth: dict[str, str], trial_id: int, name: str, files: list[Path]) -> Phase:
    assert api.proc is not None
    pid = api.proc.pid
    before, cpu_before = vm_status(pid)["VmRSS"], cpu_seconds(pid)
    with Sampler(pid) as s, ThreadPoolExecutor(len(files)) as pool:
        done = list(pool.map(lambda p: post_file(api.url, auth, trial_id, p), files))
    cpu = cpu_seconds(pid) - cpu_before
    after = settle(pid)
    hwm = vm_status(pid)["VmHWM"]
    statuses, seconds = [d[0] for d in done], [d[1] for d in done]
    peak, children_after = max(s.api_peak, before), children_rss_mb(pid)
    memory = (before, peak, after, hwm, s.children_peak, children_after)
    return Phase(name, *memory, cpu, seconds, statuses)


def run_checkout(checkout: Path, files: dict[str, list[Path]], warm: Path) -> list[Phase]:
    work = Path(tempfile.mkdtemp(prefix="bench-upload-"))
    api = Api(checkout, work / "data")
    try:
        api.start()
        auth = api.login()
        trial_id = api.trial(auth)
        # a small upload first: imports the readers (or starts the parser), so `before`
        # is the API as it runs, not as it started
        status, _ = post_file(api.url, auth, trial_id, warm)
        assert status == 201, status
        settle(api.proc.pid, 1.0)
        return [phase(api, auth, trial_id, name, paths) for name, paths in files.items()]
    finally:
        api.stop()
        shutil.rmtree(work, ignore_errors=True)


def revision(checkout: Path) -> str:
    r = subprocess.run(
        ["git", "describe", "--always", "--dirty"], cwd=checkout, capture_output=True, text=True
    )
    return r.stdout.strip() or "?"


def report(checkout: Path, phases: list[Phase]) -> None:
    print(f"\n{checkout} ({revision(checkout)}): API process VmRSS, MB")
    for p in phases:
        ok = sum(s == 201 for s in p.statuses)
        print(
            f"  {p.name:>10s}: before {p.before:6.0f}  peak {p.peak:6.0f}"
            f" (+{p.peak - p.before:4.0f})"
            f"  after {p.after:6.0f} (+{p.after - p.before:4.0f})  VmHWM {p.hwm:6.0f}"
            f"  | its children: peak {p.children_peak:5.0f}, after {p.children_after:4.0f}"
            f"  | {ok}/{len(p.statuses)} stored in {max(p.seconds):.1f} s, CPU {p.cpu_s:.1f} s"
        )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--checkout",
        type=Path,
        action="append",
        help="a StartLab source tree to start the API from (repeat to compare; default: here)",
    )
    ap.add_argument("--size-mb", type=float, default=200.0, help="size of each upload")
    ap.add_argument("--concurrent", type=int, default=4, help="uploads sent at once")
    a = ap.parse_args(argv)
    checkouts = [c.resolve() for c in (a.checkout or [REPO])]
    tmp = Path(tempfile.mkdtemp(prefix="bench-upload-files-"))
    try:
        t0 = time.perf_counter()
        body = goniometer_body(a.size_mb)
        warm = write_goniometer_csv(tmp / "warm.csv", goniometer_body(0.5, seed=1), "warm")
        files = {
            "one": [write_goniometer_csv(tmp / "one.csv", body, "one")],
            f"{a.concurrent} at once": [
                write_goniometer_csv(tmp / f"at_once_{i}.csv", body, f"at once {i}")
                for i in range(a.concurrent)
            ],
        }
        del body
        size = files["one"][0].stat().st_size / 1e6
        print(
            f"uploads: goniometer/1 CSV, {size:.0f} MB each (written in "
            f"{time.perf_counter() - t0:.1f} s); {os.cpu_count()} CPUs, load average "
            f"{os.getloadavg()[0]:.1f}"
        )
        results = {c: run_checkout(c, files, warm) for c in checkouts}
        for checkout, phases in results.items():
            report(checkout, phases)
        if len(results) == 2:
            (old, new) = results.values()
            for o, n in zip(old, new, strict=True):
                grow_o, grow_n = o.peak - o.before, n.peak - n.before
                print(
                    f"  {o.name}: peak growth {grow_o:.0f} -> {grow_n:.0f} MB "
                    f"({grow_o / max(grow_n, 1):.0f}x less); after {o.after - o.before:.0f} -> "
                    f"{n.after - n.before:.0f} MB"
                )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
