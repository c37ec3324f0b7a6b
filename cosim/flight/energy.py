"""Battery and energy: integrating electrical power, state of charge, and the energy needed to get home.

    E_left(t + dt) = E_left(t) - P_elec dt / 3600                       [Wh]
    SoC = E_left / E_usable

Flying home at airspeed V along bearing chi through a wind w (towards-vector):

    w_along = w . u,  w_cross = w x u,   Vg = w_along + sqrt(V^2 - w_cross^2)      (wind triangle)
    E_home = P_cruise d / Vg / 3600                                                 [Wh]

(infinite when the crosswind is faster than the aircraft or the headwind wins). The commander orders RTL
when E_left <= E_home (1 + margin) + E_reserve, with E_reserve the battery's reserve (aircraft.Battery:
20 % of the usable energy).
"""

from __future__ import annotations

import math

from cosim.flight.aircraft import Battery

RTL_MARGIN = 0.15  # on E_home: turns, climb-out and gusts on the way back


def integrate_wh(energy_left_wh: float, power_w: float, dt_s: float) -> float:
    return energy_left_wh - power_w * dt_s / 3600.0


def state_of_charge(battery: Battery, energy_left_wh: float) -> float:
    return energy_left_wh / battery.energy_wh


def groundspeed_along(airspeed_mps: float, wind_e_mps: float, wind_n_mps: float, bearing_rad: float) -> float:
    """Ground speed achievable along a bearing (clockwise from north) in the wind; <= 0 if impossible."""
    ue, un = math.sin(bearing_rad), math.cos(bearing_rad)
    along = wind_e_mps * ue + wind_n_mps * un
    cross = wind_e_mps * un - wind_n_mps * ue
    if abs(cross) >= airspeed_mps:
        return 0.0
    return along + math.sqrt(airspeed_mps * airspeed_mps - cross * cross)


def energy_to_home_wh(east_m: float, north_m: float, home_e_m: float, home_n_m: float, airspeed_mps: float,
                      wind_e_mps: float, wind_n_mps: float, cruise_power_w: float) -> float:
    """Energy to fly straight home at cruise power against the (mean) wind along the way; inf if never."""
    de, dn = home_e_m - east_m, home_n_m - north_m
    d = math.hypot(de, dn)
    if d < 1.0:
        return 0.0
    vg = groundspeed_along(airspeed_mps, wind_e_mps, wind_n_mps, math.atan2(de, dn))
    if vg <= 0.5:
        return math.inf
    return cruise_power_w * d / vg / 3600.0


def rtl_due(energy_left_wh: float, energy_home_wh: float, battery: Battery, margin: float = RTL_MARGIN) -> bool:
    return energy_left_wh <= energy_home_wh * (1.0 + margin) + battery.reserve_wh


def time_left_s(energy_left_wh: float, energy_home_wh: float, battery: Battery, power_w: float,
                margin: float = RTL_MARGIN) -> float:
    """Seconds of mission flying left before the return must start."""
    spare = energy_left_wh - energy_home_wh * (1.0 + margin) - battery.reserve_wh
    return max(0.0, 3600.0 * spare / power_w) if math.isfinite(spare) else 0.0
