"""Control: attitude setpoints to surfaces and throttle.

The attitude loops of the JSBSim aircraft run inside JSBSim at the physics rate, written as a systems
file (aircraft/sar_uav/systems/sar_uav_autopilot.xml; equations there):

    aileron  = 3.0 (phi_s - phi) + 1.0 int(phi_s - phi) - 0.15 p - 0.35 r     (phi_s: phi_c slewed 1 rad/s)
    elevator = -(1.6 (theta_c - theta) + 0.6 int(theta_c - theta) - 0.25 q)      (+ = nose down)
    rudder   = Ny + 4 int(Ny) + 0.3 (r - g sin(phi) cos(theta) / V)           (turn coordination)

This module owns what Python sends them: the limited attitude setpoint (bank 40 deg, pitch +-15 deg by
default, like ArduPlane's LIM_ROLL_CD / LIM_PITCH) and the throttle, and the property names. For the
point-mass model it provides the first-order roll response that stands in for the same loops:

    phi(t + dt) = phi_c + (phi - phi_c) exp(-dt / tau_phi),    tau_phi ~ 0.5 s (the JSBSim loop's roll
                                                               time constant, 1 / (1.2 x 1.9 rad/s))
with the roll rate limited to the airframe's full-aileron rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

ROLL_CMD = "ap/roll-cmd-rad"
PITCH_CMD = "ap/pitch-cmd-rad"
ENABLED = "ap/enabled"
HOLD = "ap/hold"  # pid integrators held while 1
THROTTLE = "fcs/throttle-cmd-norm"


@dataclass(frozen=True)
class AttitudeLimits:
    bank_max_rad: float = math.radians(40.0)
    pitch_max_rad: float = math.radians(15.0)
    pitch_min_rad: float = math.radians(-15.0)
    roll_tau_s: float = 0.45
    roll_rate_max_rps: float = math.radians(90.0)


class AttitudeSetpoint(NamedTuple):
    roll_rad: float
    pitch_rad: float
    throttle: float


def limit(sp: AttitudeSetpoint, lim: AttitudeLimits = AttitudeLimits()) -> AttitudeSetpoint:
    return AttitudeSetpoint(max(-lim.bank_max_rad, min(lim.bank_max_rad, sp.roll_rad)),
                            max(lim.pitch_min_rad, min(lim.pitch_max_rad, sp.pitch_rad)),
                            max(0.0, min(1.0, sp.throttle)))


def roll_response(phi_rad: float, phi_cmd_rad: float, dt_s: float,
                  lim: AttitudeLimits = AttitudeLimits()) -> float:
    """Bank after dt_s of a first-order, rate-limited roll loop (point-mass model)."""
    target = phi_cmd_rad + (phi_rad - phi_cmd_rad) * math.exp(-dt_s / lim.roll_tau_s)
    step = lim.roll_rate_max_rps * dt_s
    return phi_rad + max(-step, min(step, target - phi_rad))
