"""Tyre: Pacejka longitudinal force, slip with relaxation, vertical spring-damper, rolling
resistance, and (optional) aerodynamic drag. Thesis Sec. 3.1-3.2.

All functions accept floats, NumPy arrays or CasADi symbols.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from worker.sim.smoothing import pos, sabs, ssign


class TyreParams(BaseModel):
    """Defaults: Table 3.1 (Bulsink et al. [53]) and Sec. 3.2. Bounds: a physical tyre (the
    thesis's own c_z bounds; the others a wide margin around the table values)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    C: float = Field(1.0, ge=0.5, le=2.0, description="Table 3.1 shape factor")
    D: float = Field(
        1.642, ge=0.3, le=3.0, description="Table 3.1 friction coefficient μx (Fx/Fz at saturation)"
    )
    E: float = Field(0.0, ge=-2.0, le=1.0, description="Table 3.1 curvature")
    K: float = Field(
        12.0, ge=1.0, le=60.0, description="Table 3.1 normalised slip stiffness (Fx/Fz per slip)"
    )
    relaxation_length: float = Field(0.3, ge=0.01, le=2.0, description="m, eq. 3.5 (B_long)")
    # midpoint of 1.7e5-2e5 (Petrone & Giubilato [56], Sec. 3.2)
    k_z: float = Field(1.85e5, ge=2e4, le=1e6, description="N/m, vertical stiffness")
    c_z: float = Field(2.5e3, ge=1e2, le=1e5, description="N·s/m, vertical damping (Sec. 3.2)")
    c_rr: float = Field(
        0.0024, ge=0.0, le=0.02, description="eq. 3.7 rolling resistance (track tubulars [8, 54])"
    )
    deflection_eps: float = Field(
        2e-4, ge=1e-6, le=1e-2, description="m, smoothing of max(0, R0 - hub height)"
    )
    speed_eps: float = Field(0.01, ge=1e-4, le=1.0, description="m/s, smoothing of |Vx| (eq. 3.5)")
    spin_width: float = Field(
        0.05, ge=1e-4, le=1.0, description="rad/s, smoothing of sign(Ω) in rolling resistance"
    )

    @property
    def B(self) -> float:
        return self.K / (self.C * self.D)  # Table 3.1: B = K / (C D)


DEFAULT_TYRE = TyreParams()


def pacejka_fx(slip, fz, tp: TyreParams = DEFAULT_TYRE):
    """Eq. 3.2: Fx = Fz D sin(C atan(Bε - E(Bε - atan(Bε))))."""
    b_e = tp.B * slip
    return fz * tp.D * np.sin(tp.C * np.arctan(b_e - tp.E * (b_e - np.arctan(b_e))))


def slip_rate(slip, omega_r, vx, tp: TyreParams = DEFAULT_TYRE):
    """Eq. 3.5: dε/dt = (ΩR - Vx)/B_long - ε|Vx|/B_long (|Vx| smoothed, speed_eps).

    Steady state recovers eq. 3.4 ε = (ΩR - Vx)/|Vx| while staying finite at Vx = 0.
    """
    return (omega_r - vx) / tp.relaxation_length - slip * sabs(
        vx, tp.speed_eps
    ) / tp.relaxation_length


def deflection(r0, hub_height, tp: TyreParams = DEFAULT_TYRE):
    """Tyre deflection ρ = smooth max(0, R0 - hub height), m (flat track at z = 0)."""
    return pos(r0 - hub_height, tp.deflection_eps)


def vertical_force(rho, rho_dot, k_z, c_z):
    """Eq. 3.3: Fz = k_z ρ + c_z ρ̇."""
    return k_z * rho + c_z * rho_dot


def rolling_moment(r0, fz, c_rr, spin, tp: TyreParams = DEFAULT_TYRE):
    """Eq. 3.7: M_y = R0 Fz C_rr, opposing the wheel spin (smooth sign)."""
    return r0 * fz * c_rr * ssign(spin, tp.spin_width)


AIR_DENSITY = 1.225  # kg/m^3, Sec. 3.1
CDA_DEFAULT = 0.33  # m^2, Sec. 3.1 [66]; drag is OFF by default (CdA parameter = 0)


def drag_force(v, cda, rho_air: float = AIR_DENSITY):
    """Eq. 3.1: F_D = ½ ρ v² C_D A, opposing v (v|v| smoothed at 1 mm/s)."""
    return 0.5 * rho_air * cda * v * sabs(v, 1e-3)
