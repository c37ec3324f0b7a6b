"""Estimator: the navigation state the autopilot flies on.

`Truth` passes the simulator's state through unchanged (the co-simulation studies planners, not
navigation errors, unless the scenario asks for the filter). `GpsImuKalman` is a navigation filter
(filterpy KalmanFilter) over

    x = [e, n, h, v_e, v_n, v_h]        (local east/north/up, m and m/s)

Sensors, each with noise drawn only from the numpy Generator passed in:

  * IMU accelerometer: the aircraft's specific force in body axes f_b (JSBSim: g (Nx, Ny, -Nz) at the
    CG), measured as f_m = f_b + b + w, with a constant bias b ~ N(0, sigma_b^2) per axis drawn once per
    flight (a calibrated MEMS part, sigma_b 0.05 m/s^2 = 5 mg) and white noise w (sigma 0.1 m/s^2 per
    guidance-tick sample, 10 Hz). AHRS attitude: truth plus white noise (sigma 0.5 deg).
  * GPS at 5 Hz: position (sigma 1.5 m horizontal, 3 m vertical) and velocity (0.1 m/s); a u-blox
    M8-class receiver.
  * Barometer sampled every guidance tick: height, sigma 0.5 m (averaged over the GPS interval).
  * Airspeed sensor (pitot): sigma 0.3 m/s, passed to TECS in the NavState.

Prediction uses the measured specific force rotated to the navigation frame with the AHRS attitude plus
gravity (a control input):

    a_ned = C_nb(phi, theta, psi) f_m + (0, 0, g),     u = (a_e, a_n, a_up) = (a_ned[1], a_ned[0], -a_ned[2])
    x' = F x + B u,  F = [[I, dt I], [0, I]],  B = [[dt^2/2 I], [dt I]],  Q = B B^T sigma_u^2

with u the trapezoid mean of the previous and the current sample, and C_nb the body-to-NED rotation
Rz(psi) Ry(theta) Rx(phi). GPS updates position and velocity (H = I), the barometer the height. The bias
is left to the GPS velocity updates (over 0.2 s it moves the position by b dt^2 / 2 < 1 mm) and covered
by sigma_u.

Steady state: F, B, Q, H and R are constant while the fix interval is, so the covariance recursion (the
Riccati equation, which does not depend on the measurements) converges to a fixed P and gain K (here
within about two minutes of flight: the relative change of P halves every 5 s). Once filterpy's
posterior P changes by less than STEADY_RTOL (relative) from one fix to the next, the filter keeps that
P and K and each fix only does x = F x + B u; x += K (z - H x): what filterpy would compute to within
that tolerance (an hour's flight at 10 Hz differs by < 1e-6 m; tests/test_autopilot.py checks ten
minutes), at a fifth of the cost. kf.x then holds the posterior of the last full update and `x_post`
the current one. A change of the fix interval goes back to the full filterpy recursion until it
converges again; steady_rtol = 0 keeps the full recursion throughout.

Noise: standard normals are drawn from the Generator in blocks of NOISE_BLOCK and consumed in order, so
the same seed gives the same flight (and the same numbers as drawing them one call at a time).

Speed: the per-tick sensor models and dead reckoning (`_imu_tick`) and the steady-gain fix (`_steady_fix`)
are compiled with numba; filterpy runs the fixes until the gain has converged.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.autopilot import NavState
from cosim.jit import jit

G = 9.80665
STEADY_RTOL = 1e-9  # relative change of P between fixes below which the gain is frozen
NOISE_BLOCK = 32768  # about 5 min of flight (8 per tick, 6 per fix); a refill is a Python tick


@jit()
def body_to_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[tuple[float, float, float], ...]:
    """C_nb = Rz(psi) Ry(theta) Rx(phi): body (forward, right, down) to north/east/down, as row tuples."""
    cf, sf = math.cos(roll_rad), math.sin(roll_rad)
    ct, st = math.cos(pitch_rad), math.sin(pitch_rad)
    cp, sp = math.cos(yaw_rad), math.sin(yaw_rad)
    return ((ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
            (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
            (-st, sf * ct, cf * ct))


@jit()
def accel_enu_from_specific_force(f_body, roll_rad: float, pitch_rad: float,
                                  yaw_rad: float) -> tuple[float, float, float]:
    """Kinematic acceleration (east, north, up) from the body specific force: a_ned = C_nb f_b + (0, 0, g)."""
    c = body_to_ned(roll_rad, pitch_rad, yaw_rad)
    fx, fy, fz = f_body
    an = c[0][0] * fx + c[0][1] * fy + c[0][2] * fz
    ae = c[1][0] * fx + c[1][1] * fy + c[1][2] * fz
    ad = c[2][0] * fx + c[2][1] * fy + c[2][2] * fz + G
    return ae, an, -ad


def specific_force_from_accel_enu(a_enu, roll_rad: float, pitch_rad: float,
                                  yaw_rad: float) -> tuple[float, float, float]:
    """The inverse: what a body-fixed accelerometer reads, f_b = C_nb^T (a_ned - (0, 0, g))."""
    c = body_to_ned(roll_rad, pitch_rad, yaw_rad)
    ae, an, au = a_enu
    v = (an, ae, -au - G)
    return tuple(c[0][i] * v[0] + c[1][i] * v[1] + c[2][i] * v[2] for i in range(3))


@jit()
def _imu_tick(z, i, roll, pitch, yaw, alt_m, airspeed_mps, f0, f1, f2, bias, sig, x, u_prev, u_sum, acc, dt,
              integrate):
    """One tick of the sensor models and the dead reckoning (compiled: it runs every guidance tick).

    z[i:i+8] are the tick's standard normals: AHRS roll, pitch, yaw, accelerometer x, y, z, barometer,
    pitot; sig = (baro, airspeed, attitude, accel) sigmas. With `integrate`, x (e, n, h, ve, vn, vh) moves
    by the trapezoid of the previous and this tick's acceleration, which is also summed into u_sum, and
    the barometer into acc = (sum, count). Returns the estimate, the pitot airspeed, the AHRS attitude and
    the accelerometer's body-x reading (bias and noise as the filter saw it).
    """
    sb, sas, satt, sacc = sig[0], sig[1], sig[2], sig[3]
    r = roll + satt * z[i]
    p = pitch + satt * z[i + 1]
    y = yaw + satt * z[i + 2]
    u = accel_enu_from_specific_force((f0 + bias[0] + sacc * z[i + 3], f1 + bias[1] + sacc * z[i + 4],
                                       f2 + bias[2] + sacc * z[i + 5]), r, p, y)
    for k in range(3):
        if integrate:
            a = 0.5 * (u[k] + u_prev[k])
            x[k] += x[k + 3] * dt + 0.5 * a * dt * dt
            x[k + 3] += a * dt
            u_sum[k] += a
        u_prev[k] = u[k]
    if integrate:
        acc[0] += alt_m + sb * z[i + 6]
        acc[1] += 1.0
    return x[0], x[1], x[2], x[3], x[4], x[5], airspeed_mps + sas * z[i + 7], r, p, y, f0 + bias[0] + sacc * z[i + 3]


@jit()
def _steady_fix(x_post, x, K, z, i, true_x, sig_gps, u_sum, acc, t):
    """A fix with the frozen gain K (6 x 7): predict x_post over the interval t with the interval's mean
    acceleration, update with the GPS fix (true_x (e, n, h, ve, vn, vh) plus sig_gps (pos, alt, vel) times
    the normals z[i:i+6]) and the mean barometer height, restart the dead reckoning x from the posterior
    and clear the interval's sums."""
    n = acc[1]
    pred = np.empty(6)
    for k in range(3):
        u = u_sum[k] / n
        pred[k] = x_post[k] + x_post[k + 3] * t + 0.5 * u * t * t
        pred[k + 3] = x_post[k + 3] + u * t
    y = np.empty(7)
    for k in range(6):
        sigma = sig_gps[0] if k < 2 else (sig_gps[1] if k == 2 else sig_gps[2])
        y[k] = true_x[k] + sigma * z[i + k] - pred[k]
    y[6] = acc[0] / n - pred[2]
    for r in range(6):
        v = pred[r]
        for c in range(7):
            v += K[r, c] * y[c]
        x_post[r] = v
        x[r] = v
    u_sum[:] = 0.0
    acc[:] = 0.0


class Truth:
    name = "truth"

    def update(self, true: NavState, imu_body_mps2=None) -> NavState:
        return true


class GpsImuKalman:
    name = "kalman"

    def __init__(self, rng: np.random.Generator, dt_s: float, gps_hz: float = 5.0,
                 gps_pos_sigma_m: float = 1.5, gps_alt_sigma_m: float = 3.0, gps_vel_sigma_mps: float = 0.1,
                 baro_sigma_m: float = 0.5, airspeed_sigma_mps: float = 0.3,
                 attitude_sigma_rad: float = math.radians(0.5), accel_noise_mps2: float = 0.1,
                 accel_bias_sigma_mps2: float = 0.05, process_sigma_mps2: float = 0.3):
        from filterpy.kalman import KalmanFilter

        self.rng = rng
        self.dt_s = dt_s
        self.gps_period_s = 1.0 / gps_hz
        self.accel_bias_mps2 = tuple(float(b) for b in rng.normal(0.0, accel_bias_sigma_mps2, 3))
        kf = KalmanFilter(dim_x=6, dim_z=6, dim_u=3)
        i3 = np.eye(3)
        kf.F = np.block([[i3, dt_s * i3], [np.zeros((3, 3)), i3]])
        kf.B = np.vstack([0.5 * dt_s * dt_s * i3, dt_s * i3])
        # sigma_u covers the accelerometer noise and bias and the gravity leaked through the AHRS error
        # (g sigma_att = 0.09 m/s^2), with margin for turbulence within a tick
        kf.Q = kf.B @ kf.B.T * process_sigma_mps2 ** 2 + np.eye(6) * 1e-6
        kf.H = np.eye(6)
        kf.R = np.diag([gps_pos_sigma_m ** 2, gps_pos_sigma_m ** 2, gps_alt_sigma_m ** 2,
                        gps_vel_sigma_mps ** 2, gps_vel_sigma_mps ** 2, gps_vel_sigma_mps ** 2])
        kf.P = np.eye(6) * 10.0
        self.kf = kf
        # One update per fix: the GPS fix (6) and the interval's mean barometer height (1) stacked, so
        # filterpy inverts one 7x7 innovation covariance instead of a 6x6 and a 1x1 (half the cost).
        self._fix_H = np.vstack([np.eye(6), [[0, 0, 1.0, 0, 0, 0]]])
        self._fix_R = np.zeros((7, 7))
        self._fix_R[:6, :6] = kf.R
        self._baro_var_m2 = baro_sigma_m ** 2
        self._next_gps_s = 0.0
        self._init = False
        self._q_sigma = process_sigma_mps2
        self._F_dt = -1.0
        self._K_ss: np.ndarray | None = None  # the steady-state gain, once the covariance has converged
        self.steady_rtol = STEADY_RTOL  # 0 keeps the full filterpy recursion at every fix
        self.full_updates = 0  # fixes that ran filterpy's predict and update (the rest used the steady gain)
        self._z = np.empty(0)
        self._zi = 0
        self._sig_gps = (gps_pos_sigma_m, gps_alt_sigma_m, gps_vel_sigma_mps)
        self._sig_tick = np.array([baro_sigma_m, airspeed_sigma_mps, attitude_sigma_rad, accel_noise_mps2])
        self._bias = np.array(self.accel_bias_mps2)
        self._x = np.zeros(6)  # the dead-reckoned estimate between fixes
        self.x_post = np.zeros(6)  # the filter's posterior at the last fix
        self._u_prev = np.zeros(3)
        self._u_sum = np.zeros(3)  # the interval's summed tick accelerations
        self._acc = np.zeros(2)  # the interval's barometer sum and tick count
        self.accel_x_mps2 = 0.0

    def _take(self, k: int) -> int:
        """Index of the next k standard normals of this filter's stream in self._z (drawn NOISE_BLOCK at a
        time)."""
        i = self._zi
        if i + k > len(self._z):  # the unused end of the block comes first: one unbroken stream
            self._z = np.concatenate((self._z[i:], self.rng.standard_normal(NOISE_BLOCK)))
            i = 0
        self._zi = i + k
        return i

    def _gps(self, true: NavState) -> np.ndarray:
        """A GPS fix (e, n, h, ve, vn, vh) of the true state."""
        sp, sa, sv = self._sig_gps
        i = self._take(6)
        return np.array(true[1:7]) + np.array([sp, sp, sa, sv, sv, sv]) * self._z[i:i + 6]

    def update(self, true: NavState, imu_body_mps2) -> NavState:
        """One guidance tick: the true state (for the GPS, baro, AHRS and pitot models) and the true body
        specific force (m/s^2) the accelerometer measures.

        The filter itself (filterpy predict + GPS and baro updates) runs at the GPS rate, as the
        measurements arrive: between fixes the estimate is dead-reckoned tick by tick with the measured
        acceleration, x_{k+1} = x_k + v_k dt + u dt^2 / 2, v_{k+1} = v_k + u dt, and at a fix the filter
        predicts over the fix interval with the interval's mean acceleration (the same kinematics) before
        the updates; the barometer samples of the interval are averaged into one update (sigma / sqrt(k)).
        """
        i = self._take(8)  # AHRS (3), accelerometer (3), barometer, pitot
        first = not self._init
        f0, f1, f2 = imu_body_mps2
        # accel_x_mps2: the accelerometer's body-x reading, for TECS's speed rate
        e, n, h, ve, vn, vh, v_air, roll, pitch, yaw, self.accel_x_mps2 = _imu_tick(
            self._z, i, true.roll_rad, true.pitch_rad, true.yaw_rad, true.alt_m, true.airspeed_mps, f0, f1, f2,
            self._bias, self._sig_tick, self._x, self._u_prev, self._u_sum, self._acc, self.dt_s, not first)
        if first:
            self.kf.x = self._gps(true)
            self._init = True
            self._next_gps_s = true.t_s + self.gps_period_s
            self.x_post[:] = self.kf.x
            self._x[:] = self.kf.x
            e, n, h, ve, vn, vh = self._x.tolist()
        elif true.t_s >= self._next_gps_s - 1e-9:
            self._next_gps_s += self.gps_period_s
            self._fix(true)
            e, n, h, ve, vn, vh = self._x.tolist()
        return NavState(true.t_s, e, n, h, ve, vn, vh, v_air, roll, pitch, yaw)

    def _fix(self, true: NavState) -> None:
        kf, n = self.kf, int(self._acc[1])
        t_int = n * self.dt_s
        if self._F_dt != t_int:  # the fix interval in ticks is constant unless the rates do not divide
            i3 = np.eye(3)
            self._F = np.block([[i3, t_int * i3], [np.zeros((3, 3)), i3]])
            self._B = np.vstack([0.5 * t_int * t_int * i3, t_int * i3])
            self._Q = self._B @ self._B.T * self._q_sigma ** 2 / max(n, 1) + np.eye(6) * 1e-6 * n
            self._F_dt = t_int
            self._K_ss = None
        if self._K_ss is not None:
            i = self._take(6)  # first: drawing a new block replaces self._z
            _steady_fix(self.x_post, self._x, self._K_ss, self._z, i, true[1:7], self._sig_gps, self._u_sum,
                        self._acc, t_int)
            return
        z = np.append(self._gps(true), self._acc[0] / n)
        kf.x = self.x_post.copy()
        p_before = kf.P.copy()
        kf.predict(u=self._u_sum / n, B=self._B, F=self._F, Q=self._Q)
        self._fix_R[6, 6] = self._baro_var_m2 / n
        kf.update(z, R=self._fix_R, H=self._fix_H)
        self.full_updates += 1
        if self.steady_rtol > 0 and np.abs(kf.P - p_before).max() <= self.steady_rtol * np.abs(kf.P).max():
            self._K_ss = kf.K.copy()
        self.x_post[:] = kf.x
        self._x[:] = kf.x
        self._u_sum[:] = 0.0
        self._acc[:] = 0.0


def make(name: str, rng: np.random.Generator | None, dt_s: float):
    if name == "truth":
        return Truth()
    if name == "kalman":
        if rng is None:
            raise ValueError("estimator 'kalman' needs a numpy Generator for its sensor noise")
        return GpsImuKalman(rng, dt_s)
    raise ValueError(f"unknown estimator '{name}'; available: truth, kalman")
