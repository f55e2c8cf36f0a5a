"""Units a coach reads: the contract and the files are SI and radians, the pages show degrees,
rpm, km/h and revolutions. One table, used by the forms (both ways) and the plots."""

from __future__ import annotations

import math
from dataclasses import dataclass

from worker.sim.units import DEG, KMH, RPM


@dataclass(frozen=True)
class DisplayUnit:
    si: str  # the SI unit as the contract's description names it
    label: str  # what the page shows
    factor: float  # display value = SI value / factor

    def show(self, v: float) -> float:
        return v / self.factor

    def si_value(self, v: float) -> float:
        return v * self.factor


UNITS = {
    "rad": DisplayUnit("rad", "°", DEG),
    "rad/s": DisplayUnit("rad/s", "rpm", RPM),
    "m/s": DisplayUnit("m/s", "km/h", KMH),
}
REVOLUTIONS = DisplayUnit("rad", "rev", 2 * math.pi)  # a total crank angle
SAME = DisplayUnit("", "", 1.0)


def unit_of(description: str | None) -> str:
    """The unit a contract field's description starts with ("rad, ...", "s", "kg·m²")."""
    head = (description or "").split(",")[0].split(" ")[0].strip()
    return head if head in _KNOWN else ""


_KNOWN = {"s", "m", "rad", "rad/s", "m/s", "kg", "kg·m²", "N·m", "m²", "1/s", "N/m", "N·s/m"}


def display(description: str | None, total_angle: bool = False) -> DisplayUnit:
    si = unit_of(description)
    if si == "rad" and total_angle:
        return REVOLUTIONS
    if si in UNITS:
        return UNITS[si]
    return DisplayUnit(si, si, 1.0) if si else SAME


def nice(v: float) -> float:
    """A displayed value without float noise (7 significant digits)."""
    return float(f"{v:.7g}")
