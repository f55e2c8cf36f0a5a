"""Benchmark: ingest + sync of a 10-minute, 6-device synthetic ergometer session.

Devices: crank IMU (MetaWear accel + gyro, 100 Hz), frame IMU (100 Hz), 4iiii-style crank
power meter (80 Hz + reed), Delsys goniometers (1000 Hz, 8 channels + accel), SRM-style
ergometer (200 Hz torque + 5 deg angle events), mocap TRC (150 Hz, 5 markers).
Target: <= 2 s and <= 500 MB peak. The session is written first (not timed); the timed
part runs in a fresh process so peak RSS covers only imports + ingest + sync.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_ingest.py [--duration 600]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FILES = {
    "crank_imu_acc": "crank_imu_Accelerometer.csv",
    "crank_imu_gyro": "crank_imu_Gyroscope.csv",
    "frame_imu": "frame_imu_Accelerometer.csv",
    "crank_pm": "crank_pm_torque.csv",
    "crank_reed": "crank_pm_reed.csv",
    "goniometer": "goniometer.csv",
    "ergometer_torque": "ergometer_torque.csv",
    "ergometer_angle": "ergometer_angle.csv",
    "mocap": "mocap.trc",
}


def ingest_and_sync(folder: Path):
    from backend.ingest import read_recording
    from backend.ingest.synchronise import synchronise_recordings

    recs = {k: read_recording(folder / f) for k, f in FILES.items()}
    sync = synchronise_recordings(
        recs,
        "crank_imu_acc",
        same_clock={
            "crank_imu_gyro": "crank_imu_acc",
            "crank_reed": "crank_pm",
            "ergometer_torque": "ergometer_angle",
        },
        crank_gyro="crank_imu_gyro",
        foot_marker="RTOE",
    )
    return recs, sync


def peak_rss_mb() -> float:
    """VmHWM of this process image. (ru_maxrss would carry over the forking parent's
    high-water mark across exec on Linux.)"""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def child(folder: Path, trace: bool) -> None:
    t_imp = time.perf_counter()
    import backend.ingest.synchronise  # noqa: F401  (a server has these loaded already)
    from backend.ingest.registry import readers

    readers()
    t_imp = time.perf_counter() - t_imp
    if trace:
        tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    recs, sync = ingest_and_sync(folder)
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {
        "seconds": dt,
        "import_s": t_imp,
        "cpu_s": cpu,
        "rss_peak_MB": peak_rss_mb(),
        "rows": sum(r.n_samples for r in recs.values()),
        "values": sum(s.data.size for r in recs.values() for s in r.streams.values()),
        "clocks": {k: (c.offset_s, c.drift, c.quality, c.method) for k, c in sync.clocks.items()},
        "unsynchronised": dict(sync.unsynchronised),
    }
    if trace:
        out["tracemalloc_peak_MB"] = tracemalloc.get_traced_memory()[1] / 1e6
    print(json.dumps(out))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--child", type=Path)
    ap.add_argument("--trace", action="store_true")
    args = ap.parse_args()
    if args.child:
        child(args.child, args.trace)
        return
    from backend.ingest.synth import write_synthetic_trial

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        truth = json.loads(
            write_synthetic_trial(
                tmp,
                seed=42,
                duration_s=args.duration,
                scenario="ergometer",
                goniometer_rate_hz=1000.0,
            ).read_text()
        )
        size = sum(f.stat().st_size for f in Path(tmp).iterdir()) / 1e6
        print(
            f"synthetic session: {args.duration:.0f} s, 6 devices, {size:.0f} MB on disk "
            f"(written in {time.perf_counter() - t0:.1f} s, not timed)"
        )
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        runs = []
        for trace in (False, False, False, True):  # 3 timed repeats, then one traced
            cmd = [sys.executable, __file__, "--child", tmp] + (["--trace"] if trace else [])
            res = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
        traced = runs.pop()
        times = sorted(r["seconds"] for r in runs)
        plain = sorted(runs, key=lambda r: r["seconds"])[1]  # the median run
        print(f"rows ingested: {plain['rows']:,} ({plain['values']:,} values)")
        print(
            f"ingest + sync wall time: median {times[1]:.2f} s of 3 fresh processes "
            f"(min {times[0]:.2f}, max {times[2]:.2f}; target <= 2 s; module imports "
            f"before it: {plain['import_s']:.2f} s; load average {os.getloadavg()[0]:.1f} "
            f"on {os.cpu_count()} CPUs; CPU time of that run {plain['cpu_s']:.2f} s)"
        )
        rss = max(r["rss_peak_MB"] for r in runs)
        print(f"peak RSS (VmHWM) of the process, imports included: {rss:.0f} MB (target <= 500 MB)")
        print(f"tracemalloc peak (Python allocations): {traced['tracemalloc_peak_MB']:.0f} MB")
        ref = {
            "crank_pm": "crank_pm",
            "goniometer": "goniometer",
            "frame_imu": "frame_imu",
            "ergometer_angle": "ergometer",
            "mocap": "mocap",
        }
        for key, dev in ref.items():
            if key not in plain["clocks"]:  # refused with a reason (e.g. a stationary IMU)
                print(f"  {key:16s} refused: {plain['unsynchronised'].get(key, 'no clock')}")
                continue
            off, drift, q, method = plain["clocks"][key]
            d = truth["devices"][dev]
            err_ms = (off - d["offset_s"]) * 1e3
            shown = "not estimated" if drift is None else f"{drift * 1e6:+6.1f} ppm"
            print(
                f"  {key:16s} {method:28s} offset err {err_ms:+7.3f} ms "
                f"(1 sample = {1e3 / d['rate_hz']:.2f} ms) drift {shown} "
                f"(true {d['drift'] * 1e6:+.1f}) quality {q if q is None else round(q, 3)}"
            )


if __name__ == "__main__":
    main()
