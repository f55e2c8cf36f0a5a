"""Unit conversions, defined once: SI inside, degrees / rpm / km/h only at the edges (file
readers, exports, the pages a coach reads). Multiply a value in the named unit by the
constant to get SI: ``cadence_rad_s = cadence_rpm * RPM``; divide to display."""

from __future__ import annotations

import math

DEG = math.pi / 180.0  # rad per degree
RPM = 2.0 * math.pi / 60.0  # rad/s per revolution per minute
KMH = 1.0 / 3.6  # m/s per km/h
PER_MINUTE = 1.0 / 60.0  # Hz per event per minute (heart rate, cadence counts)
MPH = 0.44704  # m/s per mile per hour (international mile, exact)
MILE = 1609.344  # m per mile
FOOT = 0.3048  # m per foot
