"""PowerTap CSV (CycleOps PowerAgent export, GoldenCheetah's "PowerTap CSV" layout): one row
per PowerTap recording interval, ``Minutes, Torq (N-m), Km/h, Watts, Km, Cadence, Hrate, ID``
(or MPH and Miles, and an optional altitude column). The files here are written in that
layout; the hub torque, speed and power of each row obey P = T v / r for one wheel radius.
The shared real file named after the PowerTap (goldencheetah/motoActv_powertap.csv) is a
MOTOACTV export (PROVENANCE.md): test_real_files keeps it with the MOTOACTV reader."""

from __future__ import annotations

import math

import numpy as np
import pytest

from backend.ingest import IngestError, read_recording
from tests.test_recordings_api import make_trial, upload

WHEEL_RADIUS_M = 0.335  # 700c x 23 mm: a 2.105 m circumference
INTERVAL_MIN = 0.021  # the PowerTap's 1.26-s recording interval, in minutes


def ride_rows(n: int = 40) -> list[tuple[float, ...]]:
    """(minutes, hub torque N m, speed km/h, watts, km, rpm, hr, interval id) of a ride."""
    rows, km = [], 0.0
    for i in range(n):
        kmh = 20.0 + 0.5 * i
        torque = 8.0 + 2.0 * math.sin(i / 5)
        watts = torque * (kmh / 3.6) / WHEEL_RADIUS_M
        km += kmh * INTERVAL_MIN / 60
        rows.append(
            (round(i * INTERVAL_MIN, 3), torque, kmh, round(watts), km, 85 + i % 7, -1, i // 20)
        )
    return rows


def metric_csv(rows: list[tuple[float, ...]]) -> bytes:
    lines = ["Minutes, Torq (N-m),Km/h,Watts,Km,Cadence,Hrate,ID"]
    lines += [",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in r) for r in rows]
    return ("\r\n".join(lines) + "\r\n").encode()


def imperial_csv(rows: list[tuple[float, ...]]) -> bytes:
    lines = ["Minutes,Torq (N-m),MPH,Watts,Miles,Cadence,Hrate,ID,Altitude (feet)"]
    for m, tq, kmh, w, km, cad, _hr, iid in rows:
        mph, miles = kmh / 1.609344, km / 1.609344
        lines.append(f"{m:g},{tq:g},{mph:.4f},{w},{miles:.8f},{cad},{150 + iid},{iid},{820 + iid}")
    return ("\n".join(lines) + "\n").encode()


def test_metric_powertap_csv_is_read_in_si():
    rows = ride_rows()
    rec = read_recording(metric_csv(rows), "2009_05_27_01_01_01.csv")
    assert rec.format == "powertap_csv" and rec.device_kind == "power_file"
    d = rec.stream("record").data
    assert len(d) == len(rows)
    np.testing.assert_allclose(d["time_s"], [r[0] * 60 for r in rows])
    np.testing.assert_allclose(d["wheel_torque_Nm"], [r[1] for r in rows], rtol=1e-5)
    np.testing.assert_allclose(d["speed_m_s"], [r[2] / 3.6 for r in rows], rtol=1e-5)
    np.testing.assert_allclose(d["distance_m"], [r[4] * 1000 for r in rows], rtol=1e-5)
    np.testing.assert_allclose(d["cadence_rad_s"], [r[5] * 2 * math.pi / 60 for r in rows])
    np.testing.assert_array_equal(d["interval"], [r[7] for r in rows])
    # hub torque: power = torque x wheel rate, not x cadence (a crank torque would be)
    wheel = d["wheel_torque_Nm"] * d["speed_m_s"] / WHEEL_RADIUS_M
    np.testing.assert_allclose(d["power_W"], wheel, atol=0.6)
    assert "crank_torque_Nm" not in d
    # Hrate -1 on every row: no heart-rate strap, left out and said so
    assert "heart_rate_hz" not in d
    assert "Hrate" in rec.stream("record").metadata["absent_channels"]


def test_imperial_powertap_csv_is_converted_from_miles_and_feet():
    rows = ride_rows()
    d = read_recording(imperial_csv(rows), "ride.csv").stream("record").data
    np.testing.assert_allclose(d["speed_m_s"], [r[2] / 3.6 for r in rows], rtol=1e-4)
    np.testing.assert_allclose(d["distance_m"], [r[4] * 1000 for r in rows], rtol=1e-4)
    np.testing.assert_allclose(d["altitude_m"], [(820 + r[7]) * 0.3048 for r in rows])
    np.testing.assert_allclose(d["heart_rate_hz"], [(150 + r[7]) / 60 for r in rows])


def test_truncated_powertap_csv_names_the_cut_row():
    data = metric_csv(ride_rows())
    cut = data[: len(data) // 2]
    cut = cut[: cut.rindex(b",") + 2]  # a download that stopped mid-row
    with pytest.raises(IngestError) as err:
        read_recording(cut, "ride.csv")
    e = err.value
    assert e.row is not None and "truncated" in e.message and "fields" in e.message, str(e)
    n_rows = cut.count(b"\n")  # the header is line 1: the cut row is data row n_rows
    assert e.row == n_rows


def test_powertap_csv_with_text_in_a_number_column_names_it():
    data = metric_csv(ride_rows()).replace(b"\r\n0.105,", b"\r\n0.105x,", 1)
    with pytest.raises(IngestError) as err:
        read_recording(data, "ride.csv")
    assert err.value.column == "Minutes" and err.value.row == 6, str(err.value)


def test_upload_of_a_truncated_powertap_csv_is_a_422(client, coach):
    trial_id = make_trial(client, coach)
    data = metric_csv(ride_rows())
    r = upload(client, coach, trial_id, "ride.csv", data)
    assert r.status_code == 201, r.text
    assert r.json()["validation"]["format"] == "powertap_csv"
    cut = data[: data.rindex(b",", 0, len(data) - 10) + 2]
    r = upload(client, coach, trial_id, "ride-cut.csv", cut)
    assert r.status_code == 422, r.text
    assert "truncated" in r.json()["detail"]
