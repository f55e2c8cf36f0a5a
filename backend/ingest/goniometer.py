"""Electrogoniometer calibration (Sec. 5.1.1): volts -> degrees per channel from static
jig holds, neutral-pose offset removal (standing straight = 0 for every joint, Table 3.2),
and the channel -> joint map (both hips, knees, ankles; elbow; wrist).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import TIME, ParsedRecording, ParsedStream
from worker.sim.names import MEASURED_JOINTS


@dataclass
class GoniometerCalibration:
    gain_rad_per_volt: dict[str, float]
    zero_volt: dict[str, float]
    neutral_rad: dict[str, float] = field(default_factory=dict)
    joint_map: dict[str, str] = field(default_factory=dict)  # channel -> joint
    fit_rms_rad: dict[str, float] = field(default_factory=dict)

    def angles(self, stream: ParsedStream) -> pd.DataFrame:
        """Joint angles (rad, neutral = 0) of a goniometer stream, one column per joint."""
        out = {TIME: stream.time}
        for ch, joint in self.joint_map.items():
            col = f"{ch}_V"
            if col not in stream.data:
                raise KeyError(f"stream has no channel {col}")
            raw = self.gain_rad_per_volt[ch] * (stream.data[col].to_numpy() - self.zero_volt[ch])
            out[f"{joint}_rad"] = raw - self.neutral_rad.get(ch, 0.0)
        return pd.DataFrame(out)


def parse_joint_map(text: str, file: str = "joint map") -> dict[str, str]:
    """'gonio_1=right_hip;gonio_2=left_hip' -> {channel: joint}; joints must be known."""
    out = {}
    for item in filter(None, (p.strip() for p in text.split(";"))):
        if "=" not in item:
            raise IngestError(
                file,
                f"joint map entry '{item}' has no '='",
                expected="channel=joint pairs separated by ';'",
            )
        ch, joint = (s.strip() for s in item.split("=", 1))
        if joint not in MEASURED_JOINTS:
            raise IngestError(file, f"unknown joint '{joint}'", expected=", ".join(MEASURED_JOINTS))
        out[ch] = joint
    return out


def fit_calibration(cal: ParsedRecording | ParsedStream) -> GoniometerCalibration:
    """Per-channel least-squares line angle = gain * (volts - zero) from jig holds."""
    st = cal.stream("calibration") if isinstance(cal, ParsedRecording) else cal
    gains, zeros, rms = {}, {}, {}
    for ch, g in st.data.groupby("channel"):
        v = g["volts_V"].to_numpy()
        a = g["angle_rad"].to_numpy()
        k, b = np.polyfit(v, a, 1)  # a = k v + b
        gains[ch] = float(k)
        zeros[ch] = float(-b / k)
        rms[ch] = float(np.sqrt(np.mean((k * v + b - a) ** 2)))
    return GoniometerCalibration(gains, zeros, fit_rms_rad=rms)


def with_neutral(
    cal: GoniometerCalibration, neutral: ParsedStream, joint_map: dict[str, str]
) -> GoniometerCalibration:
    """Add the neutral-pose offsets (median calibrated angle of the neutral capture)."""
    neutral_rad = {}
    for ch in joint_map:
        v = neutral.data[f"{ch}_V"].to_numpy()
        neutral_rad[ch] = float(np.median(cal.gain_rad_per_volt[ch] * (v - cal.zero_volt[ch])))
    return GoniometerCalibration(
        cal.gain_rad_per_volt, cal.zero_volt, neutral_rad, dict(joint_map), cal.fit_rms_rad
    )


def calibrate_session(
    calibration: ParsedRecording, neutral: ParsedRecording, trial: ParsedRecording
) -> GoniometerCalibration:
    """Convenience: jig fit + neutral offsets + the joint map from the trial header."""
    jm_text = trial.metadata.get("joint_map") or neutral.metadata.get("joint_map")
    if not jm_text:
        raise IngestError(
            trial.source,
            "no joint_map in the goniometer file header",
            expected="'# joint_map: gonio_1=right_hip;...'",
        )
    jm = parse_joint_map(jm_text, trial.source)
    missing = [c for c in jm if c not in set(calibration.stream("calibration").data["channel"])]
    if missing:
        raise IngestError(
            calibration.source,
            f"no calibration holds for {', '.join(missing)}",
            column="channel",
            expected="every mapped channel",
        )
    return with_neutral(fit_calibration(calibration), neutral.stream("goniometer"), jm)
