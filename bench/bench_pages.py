"""Benchmark: how fast the dashboard's pages answer in a real browser.

A fresh `startlab up` (embedded default); through the REST API a 10-minute synthetic
ergometer trial with goniometers at 1500 Hz (about 1.1 M samples in all its streams) is
uploaded and synchronised, and a small tracking fit of it solved. Then, in Debian's headless
Chromium (Playwright), each page is opened N times and timed from navigation to its plots
drawn: the trial page (recordings, sync panel with the stacked plot of every stream, the
measured signals: every series downsampled on the server) and the result page (headline,
convergence, comparison, plots). Target (issue 14): each < 1 s.

First it times the first look: from launching `startlab up` on an empty data folder to the
demo tracking result page showing its comparison table in the browser (target: < 60 s).

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_pages.py [--runs 5] [--duration 600]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.browser.conftest import CHROMIUM, CHROMIUM_FLAGS, wait_until  # noqa: E402
from tests.test_up import CRED_LINE, URL_LINE, Up  # noqa: E402

DEVICES = ("crank_imu", "crank_pm", "goniometer")
DRAWN = (
    "() => [...document.querySelectorAll('[data-figures]')]"
    ".every(c => c.dataset.rendered !== undefined)"
    " && [...document.querySelectorAll('.plot')]"
    ".filter(p => p.getBoundingClientRect().top < innerHeight).every(p => p.dataset.traces)"
)


def prepare(url: str, email: str, password: str, duration: float) -> tuple[int, int, int]:
    """(trial id, its sample count, tracking job id) through the REST API."""
    from backend.ingest.synth import write_synthetic_trial

    token = httpx.post(f"{url}/api/auth/login", json={"email": email, "password": password}).json()
    h = {"Authorization": f"Bearer {token['access_token']}"}
    c = httpx.Client(base_url=url, headers=h, timeout=600)
    athlete = c.get("/api/athletes").json()["items"][0]["id"]
    session = c.post("/api/sessions", json={"athlete_id": athlete}).json()["id"]
    trial = c.post("/api/trials", json={"session_id": session, "kind": "ergometer_seated"}).json()[
        "id"
    ]
    folder = Path(tempfile.mkdtemp())
    write_synthetic_trial(
        folder,
        seed=7,
        duration_s=duration,
        scenario="ergometer",
        devices=DEVICES,
        goniometer_rate_hz=1500.0,
    )
    samples = 0
    for f in sorted(p for p in folder.iterdir() if p.suffix == ".csv"):
        r = c.post(f"/api/trials/{trial}/recordings", files={"file": (f.name, f.read_bytes())})
        r.raise_for_status()
        samples += sum(s["n_samples"] for s in r.json()["streams"])
    c.post(f"/api/trials/{trial}/sync").raise_for_status()
    job = c.post(
        "/api/jobs",
        json={
            "kind": "ergometer-tracking",
            "trial_id": trial,
            "athlete_id": athlete,
            "settings": {"duration": 1.0, "solver": {"mesh": 15, "max_meshes": 2, "jit": False}},
        },
    ).json()["id"]
    while (status := c.get(f"/api/jobs/{job}").json()["status"]) not in ("succeeded", "failed"):
        time.sleep(1)
    assert status == "succeeded", status
    return trial, samples, job


def first_look(page, url: str, email: str, password: str, started: float) -> float:  # noqa: ANN001
    """Seconds from `startlab up` to the demo result's comparison table on screen."""
    log_in(page, url, email, password)
    while True:
        page.goto(f"{url}/jobs")
        row = page.locator("tr:has(a:has-text('ergometer-tracking'))")
        if row.count() and "succeeded" in row.first.locator(".status").inner_text():
            break
        time.sleep(0.5)
    row.first.locator("a").first.click()
    page.click("#open-result")
    page.wait_for_selector("#comparison-table tbody tr", timeout=60_000)
    return time.monotonic() - started


def log_in(page, url: str, email: str, password: str) -> None:  # noqa: ANN001
    page.goto(f"{url}/login")
    if "/login" not in page.url:
        return
    page.fill("input[name=email]", email)
    page.fill("input[name=password]", password)
    page.click("form[action='/login'] button[type=submit]")
    page.wait_for_url("**/athletes")


def time_page(page, url: str, runs: int) -> list[float]:  # noqa: ANN001
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        page.goto(url)
        wait_until(page, DRAWN, timeout_s=60, every_s=0.02)
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--duration", type=float, default=600.0)
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    started = time.monotonic()
    up = Up(Path(tempfile.mkdtemp()) / "data")
    try:
        url = up.wait_for(URL_LINE).group(1).rstrip("/")
        email, password = up.wait_for(CRED_LINE).groups()
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
            page = b.new_page(viewport={"width": 1280, "height": 900})
            seconds = first_look(page, url, email, password, started)
            print(f"first look: demo result on screen {seconds:.1f} s after `startlab up` (< 60 s)")
            trial, samples, job = prepare(url, email, password, args.duration)
            print(f"trial {trial}: {samples:,} samples ({args.duration:.0f} s); tracking job {job}")
            for name, path in (
                ("trial page", f"/trials/{trial}"),
                ("result page", f"/results/{job}?trial_id={trial}"),
            ):
                times = time_page(page, url + path, args.runs)
                print(
                    f"{name}: median {statistics.median(times):.3f} s, min {min(times):.3f} s,"
                    f" max {max(times):.3f} s over {args.runs} loads (target < 1 s)"
                )
            b.close()
    finally:
        up.ctrl_c()


if __name__ == "__main__":
    main()
