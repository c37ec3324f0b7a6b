"""Estimator: the navigation state the autopilot flies on.

`Truth` passes the simulator's state through (the default: the co-simulation studies planners, not
navigation errors). `GpsImuKalman` is a navigation filter (filterpy KalmanFilter), one per horizontal axis
pair plus height, with the state

    x = [e, n, h, v_e, v_n, v_h]

predicted with the IMU's navigation-frame accelerations (a control input, u = [a_e, a_n, a_h]):

    x' = F x + B u,  F = [[I, dt I], [0, I]],  B = [[dt^2/2 I], [dt I]],  Q = B B^T sigma_acc^2

and updated with GPS position and velocity at 5 Hz (sigma 1.5 m horizontal, 3 m vertical, 0.1 m/s; a
u-blox M8-class receiver) and the barometric height at every guidance tick (sigma 0.5 m). Airspeed and
attitude come straight from the air-data and AHRS (noise sigma 0.3 m/s, 0.5 deg). Sensor noise only
through the numpy Generator passed in.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.autopilot import NavState


class Truth:
    name = "truth"

    def update(self, true: NavState, accel_enh=None) -> NavState:
        return true


class GpsImuKalman:
    name = "kalman"

    def __init__(self, rng: np.random.Generator, dt_s: float, gps_hz: float = 5.0,
                 gps_pos_sigma_m: float = 1.5, gps_alt_sigma_m: float = 3.0, gps_vel_sigma_mps: float = 0.1,
                 baro_sigma_m: float = 0.5, airspeed_sigma_mps: float = 0.3,
                 attitude_sigma_rad: float = math.radians(0.5), accel_sigma_mps2: float = 0.3):
        from filterpy.kalman import KalmanFilter

        self.rng = rng
        self.dt_s = dt_s
        self.gps_period_s = 1.0 / gps_hz
        self.sig = (gps_pos_sigma_m, gps_alt_sigma_m, gps_vel_sigma_mps, baro_sigma_m, airspeed_sigma_mps,
                    attitude_sigma_rad, accel_sigma_mps2)
        kf = KalmanFilter(dim_x=6, dim_z=6, dim_u=3)
        i3 = np.eye(3)
        kf.F = np.block([[i3, dt_s * i3], [np.zeros((3, 3)), i3]])
        kf.B = np.vstack([0.5 * dt_s * dt_s * i3, dt_s * i3])
        kf.Q = kf.B @ kf.B.T * accel_sigma_mps2 ** 2 + np.eye(6) * 1e-6
        kf.H = np.eye(6)
        kf.R = np.diag([gps_pos_sigma_m ** 2, gps_pos_sigma_m ** 2, gps_alt_sigma_m ** 2,
                        gps_vel_sigma_mps ** 2, gps_vel_sigma_mps ** 2, gps_vel_sigma_mps ** 2])
        kf.P = np.eye(6) * 10.0
        self.kf = kf
        self._baro_H = np.array([[0, 0, 1.0, 0, 0, 0]])
        self._baro_R = np.array([[baro_sigma_m ** 2]])
        self._next_gps_s = 0.0
        self._init = False

    def update(self, true: NavState, accel_enh) -> NavState:
        kf, rng = self.kf, self.rng
        sp, sa, sv, sb, sas, satt, sacc = self.sig
        x_true = np.array([true.east_m, true.north_m, true.alt_m, true.vel_e_mps, true.vel_n_mps, true.climb_mps])
        if not self._init:
            kf.x = x_true + rng.normal(0.0, [sp, sp, sa, sv, sv, sv])
            self._init = True
            self._next_gps_s = true.t_s
        else:
            u = np.asarray(accel_enh, float) + rng.normal(0.0, sacc, 3)
            kf.predict(u=u)
        if true.t_s >= self._next_gps_s - 1e-9:
            self._next_gps_s += self.gps_period_s
            kf.update(x_true + rng.normal(0.0, [sp, sp, sa, sv, sv, sv]))
        kf.update(np.array([true.alt_m + rng.normal(0.0, sb)]), R=self._baro_R, H=self._baro_H)
        e, n, h, ve, vn, vh = (float(v) for v in kf.x)
        att = rng.normal(0.0, satt, 3)
        return NavState(true.t_s, e, n, h, ve, vn, vh, true.airspeed_mps + float(rng.normal(0.0, sas)),
                        true.roll_rad + float(att[0]), true.pitch_rad + float(att[1]), true.yaw_rad + float(att[2]))


def make(name: str, rng: np.random.Generator | None, dt_s: float):
    if name == "truth":
        return Truth()
    if name == "kalman":
        if rng is None:
            raise ValueError("estimator 'kalman' needs a numpy Generator for its sensor noise")
        return GpsImuKalman(rng, dt_s)
    raise ValueError(f"unknown estimator '{name}'; available: truth, kalman")
