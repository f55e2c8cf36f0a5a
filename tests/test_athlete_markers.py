"""Segment lengths from motion-capture markers (issue 17, item 1), over HTTP.

The expected lengths are hand checks written here: the files are read with the csv module
(TRC) or ezc3d directly (C3D), and the distances between the markers README.md names for
each segment are taken with math.dist; nothing expected comes from the code under test.
"""

from __future__ import annotations

import csv
import math
import statistics

import ezc3d
import numpy as np
import pytest

from backend.athletes.service import athlete_settings
from backend.db.engine import get_sessionmaker
from backend.db.models import Athlete
from backend.ingest.synth import write_synthetic_trial
from tests.test_recordings_api import REAL, make_trial, needs_real, upload

TRC = REAL / "wilkinson-sit-stand" / "subject01_standing_10_70.trc"
C3D = REAL / "ezc3d-testfiles"
SIDES = {"left": "l", "right": "r"}
# sit-stand (lateral) set, as README.md lists it: segment -> (proximal, distal) marker
LATERAL = {
    "thigh": ("gt", "lfc"),
    "shank": ("lfc", "lmal"),
    "foot": ("cal", "toe"),
    "upper_arm": ("acr", "lel"),
    "forearm": ("lel", "dr"),
}


def from_markers(client, user, athlete_id: int, **body):  # noqa: ANN001, ANN003, ANN201
    return client.post(
        f"/api/athletes/{athlete_id}/segments/from-markers", json=body, headers=user.headers
    )


def athlete_of(client, user, trial_id: int) -> int:  # noqa: ANN001
    return client.get(f"/api/trials/{trial_id}", headers=user.headers).json()["athlete_id"]


def trc_frames(path) -> list[dict[str, tuple[float, float, float]]]:  # noqa: ANN001
    """The TRC's frames as {marker: (x, y, z) in m}, read with the csv module."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh, delimiter="\t"))
    names = [n for n in rows[3][2:] if n]
    assert rows[2][4] == "mm"
    frames = []
    for row in rows[5:]:
        if not row or not row[0].strip():
            continue
        frames.append(
            {
                n: tuple(float(row[2 + 3 * i + k]) / 1000.0 for k in range(3))
                for i, n in enumerate(names)
            }
        )
    return frames


def mid(a, b):  # noqa: ANN001, ANN201
    return tuple((p + q) / 2 for p, q in zip(a, b, strict=True))


def sub(a, b):  # noqa: ANN001, ANN201
    return tuple(p - q for p, q in zip(a, b, strict=True))


def unit(a):  # noqa: ANN001, ANN201
    n = math.hypot(*a)
    return tuple(p / n for p in a)


def cross(a, b):  # noqa: ANN001, ANN201
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def hjc_by_hand(lasi, rasi, lpsi, rpsi, side: str):  # noqa: ANN001, ANN201
    """Harrington et al. 2007 (J Biomech 40:595), written out again: mm in the pelvis frame
    (origin mid-ASIS, z to the right ASIS, y up, x forward)."""
    o, back = mid(lasi, rasi), mid(lpsi, rpsi)
    z = unit(sub(rasi, lasi))
    y = unit(cross(z, sub(o, back)))
    x = cross(y, z)
    pw, pd = 1000 * math.dist(lasi, rasi), 1000 * math.dist(o, back)
    s = 1 if side == "right" else -1
    off = (-0.24 * pd - 9.9, -0.30 * pw - 10.9, s * (0.33 * pw + 7.3))
    return tuple(o[i] + (off[0] * x[i] + off[1] * y[i] + off[2] * z[i]) / 1000 for i in range(3))


@needs_real
def test_real_trc_lengths_match_the_hand_check_and_are_stored(client, coach, deployment):
    trial_id = make_trial(client, coach)
    aid = athlete_of(client, coach, trial_id)
    # a measured thigh mass already on the record: the length is added beside it
    r = client.patch(
        f"/api/athletes/{aid}", json={"segments": {"thigh": {"mass": 12.5}}}, headers=coach.headers
    )
    assert r.status_code == 200, r.text
    rec = upload(client, coach, trial_id, TRC.name, TRC.read_bytes())
    assert rec.status_code == 201, rec.text
    r = from_markers(client, coach, aid, recording_id=rec.json()["id"])
    assert r.status_code == 200, r.text
    got = r.json()
    assert got["marker_set"] == "lateral" and got["n_frames"] == 1000

    frames = trc_frames(TRC)
    assert len(frames) == 1000
    sample = frames[::50]  # frames 1, 51, ..., 951: the hand check
    for segment, (a, b) in LATERAL.items():
        seg = got["segments"][segment]
        for side, s in SIDES.items():
            hand = statistics.median(math.dist(f[s + a], f[s + b]) for f in sample)
            measured = seg["by_side"][side]
            assert abs(measured["length_m"] - hand) < 0.01, (segment, side, measured, hand)
            assert measured["markers"] == [s + a, s + b] and measured["n_frames"] == 1000
            every = [math.dist(f[s + a], f[s + b]) for f in frames]
            q1, _, q3 = statistics.quantiles(every, n=4, method="inclusive")
            assert measured["spread_m"] == pytest.approx(q3 - q1, abs=1e-6)
        # no frame is missing: a tie, which goes to the right side (thesis Sec. 4.1)
        assert seg["side"] == "right" and seg["length_m"] == seg["by_side"]["right"]["length_m"]
    trunk = got["segments"]["trunk"]
    hand = statistics.median(math.dist(mid(f["lgt"], f["rgt"]), f["c7"]) for f in sample)
    assert abs(trunk["length_m"] - hand) < 0.01 and trunk["side"] == "central"
    assert got["not_measured"]["hand"]["reason"].startswith("the set has no hand marker")

    stored = client.get(f"/api/athletes/{aid}", headers=coach.headers).json()
    segs, sources = stored["segments"], stored["segment_sources"]
    assert segs["thigh"] == {"mass": 12.5, "length": got["segments"]["thigh"]["length_m"]}
    for segment in ("shank", "foot", "upper_arm", "forearm"):
        assert segs[segment] == {"length": got["segments"][segment]["length_m"]}
    rows = ("lower_trunk", "mid_trunk", "upper_trunk")
    assert sum(segs[r]["length"] for r in rows) == pytest.approx(trunk["length_m"], abs=1e-12)
    assert "hand" not in segs
    thigh = sources["thigh"]
    assert thigh["recording_id"] == rec.json()["id"] and thigh["filename"] == TRC.name
    assert thigh["method"] == "markers" and thigh["markers"] == ["rgt", "rlfc"]
    assert thigh["spread_m"] == got["segments"]["thigh"]["spread_m"]
    assert thigh["n_frames"] == 1000 and sources["upper_trunk"]["segment"] == "trunk"

    # the model built for this athlete (job settings from the row -> model parameters)
    from worker.sim import AthleteBody, Bicycle
    from worker.sim.constants import rider_constants

    with get_sessionmaker(deployment.effective_database_url)() as db:
        row = db.get(Athlete, aid)
        body = AthleteBody.model_validate(athlete_settings(row))
    p = rider_constants(body, Bicycle())
    assert p["thigh.length"] == got["segments"]["thigh"]["length_m"]
    assert p["shank.length"] == got["segments"]["shank"]["length_m"]
    assert p["thigh.mass"] == 12.5

    # a length typed in afterwards is no longer the recording's: its source goes
    r = client.patch(
        f"/api/athletes/{aid}",
        json={"segments": {**segs, "thigh": {"mass": 12.5, "length": 0.45}}},
        headers=coach.headers,
    )
    assert r.status_code == 200, r.text
    assert "thigh" not in r.json()["segment_sources"] and "shank" in r.json()["segment_sources"]


@needs_real
def test_real_c3d_medial_lateral_set_matches_the_hand_check(client, coach):
    trial_id = make_trial(client, coach)
    aid = athlete_of(client, coach, trial_id)
    path = C3D / "FP_Type3.c3d"
    rec = upload(client, coach, trial_id, path.name, path.read_bytes())
    assert rec.status_code == 201, rec.text
    r = from_markers(client, coach, aid, recording_id=rec.json()["id"], side="left")
    assert r.status_code == 200, r.text
    got = r.json()
    assert got["marker_set"] == "medial-lateral" and got["n_frames"] == 2

    c = ezc3d.c3d(str(path))
    labels = c["parameters"]["POINT"]["LABELS"]["value"]
    pts = c["data"]["points"]
    frames = [
        {lab: tuple(float(pts[k, i, f]) / 1000 for k in range(3)) for i, lab in enumerate(labels)}
        for f in range(pts.shape[2])
    ]
    for side, s in SIDES.items():
        S = s.upper()
        knee = [mid(f[S + "KL"], f[S + "KM"]) for f in frames]
        hip = [hjc_by_hand(f["LASIS"], f["RASIS"], f["LPSIS"], f["RPSIS"], side) for f in frames]
        thigh = statistics.median(map(math.dist, hip, knee))
        shank = statistics.median(
            math.dist(k, f[S + "AL"]) for k, f in zip(knee, frames, strict=True)
        )
        assert got["segments"]["thigh"]["by_side"][side]["length_m"] == pytest.approx(
            thigh, abs=1e-6
        )
        assert got["segments"]["shank"]["by_side"][side]["length_m"] == pytest.approx(
            shank, abs=1e-6
        )
    assert got["segments"]["thigh"]["side"] == "left"  # as asked
    assert got["stored"] == {
        "thigh": got["segments"]["thigh"]["by_side"]["left"]["length_m"],
        "shank": got["segments"]["shank"]["by_side"]["left"]["length_m"],
    }
    assert "toe tip" in got["not_measured"]["foot"]["reason"]
    assert set(got["not_measured"]) == {"foot", "upper_arm", "forearm", "hand", "trunk"}


def write_c3d(path, labels: list[str], xyz_mm: np.ndarray, rate: float = 100.0) -> None:  # noqa: ANN001
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, len(labels), xyz_mm.shape[2]))
    pts[:3] = xyz_mm
    c["data"]["points"] = pts
    c.write(str(path))


# a Plug-in Gait rider standing in the lab (x forward, y to the left, z up), mm
PIG_MM = {
    "LASI": (0.0, 125.0, 1000.0),
    "RASI": (0.0, -125.0, 1000.0),
    "LPSI": (-150.0, 45.0, 1000.0),
    "RPSI": (-150.0, -45.0, 1000.0),
    "LKNE": (-20.0, 140.0, 480.0),
    "RKNE": (-30.0, -140.0, 490.0),
    "LANK": (-60.0, 120.0, 70.0),
    "RANK": (-55.0, -120.0, 75.0),
    "LHEE": (-110.0, 110.0, 40.0),
    "RHEE": (-110.0, -110.0, 40.0),
    "LTOE": (90.0, 100.0, 30.0),
    "RTOE": (90.0, -100.0, 30.0),
    "C7": (-80.0, 0.0, 1520.0),
    "RSHO": (-40.0, -190.0, 1480.0),
    "RELB": (-60.0, -230.0, 1170.0),
    "RWRA": (-30.0, -230.0, 920.0),
    "RWRB": (-50.0, -260.0, 915.0),
    "RFIN": (-45.0, -250.0, 840.0),
}


def test_c3d_with_known_positions_gives_the_exact_lengths(client, coach, tmp_path):
    trial_id = make_trial(client, coach)
    aid = athlete_of(client, coach, trial_id)
    n = 10
    labels = [f"Rider:{m.lower() if m == 'C7' else m}" for m in PIG_MM]  # prefix, case
    xyz = np.repeat(np.array(list(PIG_MM.values())).T[:, :, None], n, axis=2)
    xyz[:, list(PIG_MM).index("RKNE"), 2:5] = np.nan  # occluded: 3 frames of the right knee
    path = tmp_path / "pig_static.c3d"
    write_c3d(path, labels, xyz)
    rec = upload(client, coach, trial_id, path.name, path.read_bytes())
    assert rec.status_code == 201, rec.text
    r = from_markers(client, coach, aid, recording_id=rec.json()["id"])
    assert r.status_code == 200, r.text
    got = r.json()
    assert got["marker_set"] == "plug-in-gait"

    m = {k: tuple(v / 1000 for v in p) for k, p in PIG_MM.items()}
    # the pelvis is square to the lab: Harrington's offsets by hand, PW 250 mm, PD 150 mm
    rhjc = (-0.0459, -0.0898, 0.9141)  # x -0.24*150-9.9, z -0.30*250-10.9, y -(0.33*250+7.3)
    lhjc = (-0.0459, 0.0898, 0.9141)
    assert hjc_by_hand(m["LASI"], m["RASI"], m["LPSI"], m["RPSI"], "right") == pytest.approx(rhjc)
    segs = got["segments"]
    expect = {
        ("thigh", "left"): math.dist(lhjc, m["LKNE"]),
        ("thigh", "right"): math.dist(rhjc, m["RKNE"]),
        ("shank", "left"): math.dist(m["LKNE"], m["LANK"]),
        ("shank", "right"): math.dist(m["RKNE"], m["RANK"]),
        ("upper_arm", "right"): math.dist(m["RSHO"], m["RELB"]),
        ("forearm", "right"): math.dist(m["RELB"], mid(m["RWRA"], m["RWRB"])),
        ("hand", "right"): math.dist(mid(m["RWRA"], m["RWRB"]), m["RFIN"]),
    }
    for (segment, side), length in expect.items():
        assert segs[segment]["by_side"][side]["length_m"] == pytest.approx(length, abs=1e-6)
        assert segs[segment]["by_side"][side]["spread_m"] == pytest.approx(0.0, abs=1e-6)
    assert segs["trunk"]["length_m"] == pytest.approx(math.dist(mid(lhjc, rhjc), m["C7"]), abs=1e-6)
    # frames without the right knee are skipped; the left side, complete, is the one stored
    assert segs["thigh"]["by_side"]["right"]["n_frames"] == 7
    assert segs["thigh"]["side"] == "left" and segs["thigh"]["by_side"]["left"]["n_frames"] == 10
    assert segs["upper_arm"]["side"] == "right"  # the only arm
    # the markers as the file names them
    assert segs["trunk"]["markers"] == [
        f"Rider_{m}" for m in ("LASI", "RASI", "LPSI", "RPSI", "c7")
    ]
    # Plug-in Gait's TOE is on the 2nd metatarsal head: no foot length from it
    assert "2nd metatarsal" in got["not_measured"]["foot"]["reason"]
    stored = client.get(f"/api/athletes/{aid}", headers=coach.headers).json()["segments"]
    assert stored["thigh"]["length"] == pytest.approx(expect["thigh", "left"], abs=1e-6)
    assert "foot" not in stored


@needs_real
def test_c3d_without_leg_markers_is_a_422_naming_them(client, coach):
    trial_id = make_trial(client, coach)
    aid = athlete_of(client, coach, trial_id)
    path = C3D / "read_NOTworking2.c3d"  # Plug-in Gait upper body: no knee or ankle markers
    rec = upload(client, coach, trial_id, path.name, path.read_bytes())
    assert rec.status_code == 201, rec.text
    r = from_markers(client, coach, aid, recording_id=rec.json()["id"])
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    problem = r.json()
    assert path.name in problem["detail"] and "thigh and shank" in problem["detail"]
    for name in ("LKNE", "LANK", "RKNE", "RANK"):
        assert name in problem["detail"]
    pig = problem["missing"]["plug-in-gait"]
    assert {"LKNE", "LANK"} <= set(pig["left"]) and {"RKNE", "RANK"} <= set(pig["right"])
    assert "LSHO" not in pig["left"]  # present in the file
    stored = client.get(f"/api/athletes/{aid}", headers=coach.headers).json()
    assert stored["segments"] == {} and stored["segment_sources"] == {}


def test_wrong_team_other_athlete_and_non_marker_recordings(client, coach, other_coach, tmp_path):
    trial_id = make_trial(client, coach)
    aid = athlete_of(client, coach, trial_id)
    labels = list(PIG_MM)
    xyz = np.array(list(PIG_MM.values())).T[:, :, None].repeat(3, axis=2)
    write_c3d(tmp_path / "pig.c3d", labels, xyz)
    mocap = upload(client, coach, trial_id, "pig.c3d", (tmp_path / "pig.c3d").read_bytes())
    assert mocap.status_code == 201, mocap.text
    mocap_id = mocap.json()["id"]

    # another team: its athlete, or this team's recording on its own athlete: 404
    assert from_markers(client, other_coach, aid, recording_id=mocap_id).status_code == 404
    their_aid = athlete_of(client, other_coach, make_trial(client, other_coach))
    r = from_markers(client, other_coach, their_aid, recording_id=mocap_id)
    assert r.status_code == 404
    assert r.json()["detail"] == f"recording {mocap_id} not found"

    # a recording of another athlete of the team
    other_aid = athlete_of(client, coach, make_trial(client, coach))
    r = from_markers(client, coach, other_aid, recording_id=mocap_id)
    assert r.status_code == 422 and "another athlete's trial" in r.json()["detail"]

    # a recording without markers
    write_synthetic_trial(tmp_path, seed=3, scenario="track", duration_s=4.0)
    acc = next(tmp_path.glob("*Accelerometer*.csv"))
    plain = upload(client, coach, trial_id, acc.name, acc.read_bytes())
    assert plain.status_code == 201, plain.text
    r = from_markers(client, coach, aid, recording_id=plain.json()["id"])
    assert r.status_code == 422, r.text
    assert "no marker stream" in r.json()["detail"] and acc.name in r.json()["detail"]

    # a window without frames; a window the wrong way round
    r = from_markers(client, coach, aid, recording_id=mocap_id, start_s=50.0)
    assert r.status_code == 422 and "no frame between" in r.json()["detail"]
    r = from_markers(client, coach, aid, recording_id=mocap_id, start_s=1.0, end_s=0.5)
    assert r.status_code == 422 and "end_s" in r.json()["detail"]
    assert client.get(f"/api/athletes/{aid}", headers=coach.headers).json()["segments"] == {}

    # the window limits the frames used
    r = from_markers(client, coach, aid, recording_id=mocap_id, start_s=0.0, end_s=0.015)
    assert r.status_code == 200, r.text
    assert r.json()["n_frames"] == 2 and r.json()["window_s"] == [0.0, 0.01]


def test_a_length_the_contract_refuses_stores_nothing(client, coach, tmp_path):
    trial_id = make_trial(client, coach)
    aid = athlete_of(client, coach, trial_id)
    giant = dict(PIG_MM, LKNE=(-20.0, 140.0, -900.0), RKNE=(-30.0, -140.0, -900.0))
    xyz = np.array(list(giant.values())).T[:, :, None].repeat(2, axis=2)
    write_c3d(tmp_path / "giant.c3d", list(giant), xyz)
    rec = upload(client, coach, trial_id, "giant.c3d", (tmp_path / "giant.c3d").read_bytes())
    assert rec.status_code == 201, rec.text
    r = from_markers(client, coach, aid, recording_id=rec.json()["id"])
    assert r.status_code == 422, r.text
    assert "segments.thigh.length" in r.json()["detail"]
    assert client.get(f"/api/athletes/{aid}", headers=coach.headers).json()["segments"] == {}
