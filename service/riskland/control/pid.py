"""The paper's PD control, with an integral term for wind.

The derivative is taken on the measurement and low-pass filtered: differentiating the
measurement, not the error, keeps a jump of the setpoint (a new landing spot) from kicking the
output, and the filter keeps sensor noise from reaching the attitude.

The paper's horizontal law is PD. Against a steady wind a PD holds the vehicle off its target by
(drag·wind)/(m·g·Kp): 1.8 m in a 3.6 m/s wind with the default gains, more than τ, so the spot
never becomes consistent and the vehicle never descends. The integral removes that offset; it is
clamped (anti-windup) and only integrates near the target, so a long approach does not wind it up.
Away from the target it leaks rather than freezes: a frozen integral near its clamp balances the P
term just outside the zone, and the vehicle would hover there, off its target, for good.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from riskland.config import ControlConfig
from riskland.geometry import ned_to_heading


@dataclass(frozen=True)
class PIDGains:
    kp: float
    kd: float
    derivative_tau_s: float = 0.0
    ki: float = 0.0
    integral_limit: float = math.inf
    leak_tau_s: float = math.inf  # while not integrating, the integral decays with this time constant


class PIDController:
    """u = kp·e + ∫ki·e dt − kd·ẏ_filtered, with e = setpoint − y and the integral clamped."""

    def __init__(self, gains: PIDGains) -> None:
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        self._last_t: float | None = None
        self._last_y = 0.0
        self.rate = 0.0
        self.integral = 0.0

    def update(self, setpoint: float, measurement: float, t: float, integrate: bool = True) -> float:
        g = self.gains
        error = setpoint - measurement
        if self._last_t is not None and t > self._last_t:
            dt = t - self._last_t
            raw = (measurement - self._last_y) / dt
            alpha = dt / (g.derivative_tau_s + dt)
            self.rate += alpha * (raw - self.rate)
            if integrate and g.ki:
                self.integral = min(max(self.integral + g.ki * error * dt, -g.integral_limit), g.integral_limit)
            elif not integrate:
                self.integral *= math.exp(-dt / g.leak_tau_s)
        if self._last_t is None or t > self._last_t:
            self._last_t, self._last_y = t, measurement
        return g.kp * error + self.integral - g.kd * self.rate

    def pause(self) -> None:
        """The measurement is gone for a while: the next update starts its derivative afresh
        instead of reading the gap's jump as a rate."""
        self._last_t, self.rate = None, 0.0


DRIFT_TAU_S = 1.0
HOLD_TAU_S = 2.0


class HorizontalController:
    """Target ground point → roll and pitch (radians), tilt-limited.

    PID on north and east gives a desired tilt vector in NED; it is turned into the body's
    heading frame, where pitching nose-down (negative pitch) moves forward and rolling right
    (positive roll) moves right.
    """

    def __init__(self, config: ControlConfig) -> None:
        gains = PIDGains(
            config.horizontal_kp,
            config.horizontal_kd,
            config.derivative_tau_s,
            config.horizontal_ki,
            math.radians(config.horizontal_integral_limit_deg),
            config.horizontal_integral_leak_s,
        )
        self.north = PIDController(gains)
        self.east = PIDController(gains)
        self.error_limit_m = config.horizontal_error_limit_m
        self.integral_zone_m = config.horizontal_integral_zone_m
        self.integral_speed_m_s = config.horizontal_integral_speed_m_s
        self.tilt_limit_rad = math.radians(config.tilt_limit_deg)
        self.reset()

    def reset(self) -> None:
        self.north.reset()
        self.east.reset()
        self.drift_ne = np.zeros(2)
        """The velocity averaged over DRIFT_TAU_S: gusts average out of it, a chase does not."""
        self._last_t: float | None = None
        self._mean_tilt = np.zeros(2)  # (roll, pitch) averaged over HOLD_TAU_S
        self._t_tilt: float | None = None

    def update(self, target_ne: np.ndarray, position_ne: np.ndarray, yaw_rad: float, t: float) -> tuple[float, float]:
        error = np.asarray(target_ne, float) - np.asarray(position_ne, float)
        norm = float(np.linalg.norm(error))
        if norm > self.error_limit_m:
            # Clipping the error, not the output, caps the approach speed at kp/kd · limit.
            error *= self.error_limit_m / norm
        if self._last_t is not None and t > self._last_t:
            dt = t - self._last_t
            self.drift_ne += dt / (DRIFT_TAU_S + dt) * (np.array([self.north.rate, self.east.rate]) - self.drift_ne)
        self._last_t = t
        # Integrate only near the target and not drifting: chasing a spot that moves with the
        # vehicle's view, the integral otherwise overshoots into a limit cycle that holds p̄
        # 1.5 m off the vehicle for minutes (found flying the network over gates_video6).
        near = norm < self.integral_zone_m and float(np.linalg.norm(self.drift_ne)) < self.integral_speed_m_s
        tilt_ne = np.array(
            [
                self.north.update(position_ne[0] + error[0], position_ne[0], t, near),
                self.east.update(position_ne[1] + error[1], position_ne[1], t, near),
            ]
        )
        forward, right = ned_to_heading(tilt_ne, yaw_rad)
        pitch, roll = -forward, right
        magnitude = math.hypot(pitch, roll)
        if magnitude > self.tilt_limit_rad:
            pitch, roll = pitch * self.tilt_limit_rad / magnitude, roll * self.tilt_limit_rad / magnitude
        if dt_tilt := (t - self._t_tilt if self._t_tilt is not None else 0.0):
            self._mean_tilt += dt_tilt / (HOLD_TAU_S + dt_tilt) * (np.array([roll, pitch]) - self._mean_tilt)
        self._t_tilt = t
        return roll, pitch


    def hold(self) -> tuple[float, float]:
        """Roll and pitch with no position to steer by: the tilt steered, averaged over the last
        HOLD_TAU_S, which is what held the vehicle against the wind (the steering's own pushes
        average out of it). Steering on a frozen position instead would wind the vehicle up
        toward a target it believes it never reaches; the last tilt alone carries its push on."""
        for axis in (self.north, self.east):
            axis.pause()
        self._last_t = None
        return float(self._mean_tilt[0]), float(self._mean_tilt[1])


class AltitudeController:
    """z_c = Kp_z·(z_d − z) − Kd_z·ż, as a climb rate (up-positive), rate-limited."""

    def __init__(self, config: ControlConfig) -> None:
        self.pd = PIDController(PIDGains(config.altitude_kp, config.altitude_kd, config.derivative_tau_s))
        self.max_climb = config.max_climb_m_s
        self.max_descent = config.max_descent_m_s

    def reset(self) -> None:
        self.pd.reset()

    def update(self, target_altitude_m: float, altitude_m: float, t: float, max_descent_m_s: float | None = None) -> float:
        """The climb rate; `max_descent_m_s` tightens the descent limit for this step."""
        climb = self.pd.update(target_altitude_m, altitude_m, t)
        limit = self.max_descent if max_descent_m_s is None else min(self.max_descent, max_descent_m_s)
        return min(max(climb, -limit), self.max_climb)
