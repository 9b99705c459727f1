"""The descent: how fast the altitude target z_d drops (Δz per second), and the law that drops it.

The paper lowers z_d at one rate from any height. riskland drops it faster high up, where the
vehicle has time and height to stop and look again, but only as fast as the ground around the
spot is clear: near a hazard, or below `slow_below_m`, it is the paper's rate again.
"""

from __future__ import annotations

from dataclasses import replace

from riskland.config import DescentConfig


SINK_MARGIN = 1.25
"""The vehicle may sink this much faster than the law's rate, to catch up with its target; no
more, so that when the rate falls low down the vehicle slows with it, instead of sinking on
towards a target that the faster rate above left metres below it."""


def sink_limit_m_s(rate_m_s: float | None) -> float | None:
    """The most the altitude controller may command downwards at this rate (None: no limit of
    the law's own)."""
    return None if rate_m_s is None else SINK_MARGIN * rate_m_s


def descent_rate(config: DescentConfig, altitude_m: float, clearance_m: float | None) -> float:
    """Δz per second at `altitude_m`, with the nearest high-risk ground `clearance_m` from the
    spot (None: none in view). `rate_m_s` at or below `slow_below_m`, rising linearly to
    `fast_rate_m_s` at `fast_above_m`, scaled down in proportion while clearance is under
    `clear_m`."""
    span = config.fast_above_m - config.slow_below_m
    height = min(max((altitude_m - config.slow_below_m) / span, 0.0), 1.0)
    clear = 1.0 if clearance_m is None else min(max(clearance_m / config.clear_m, 0.0), 1.0)
    return config.rate_m_s + (config.fast_rate_m_s - config.rate_m_s) * height * clear


def within_autopilot_limit(config: DescentConfig, autopilot_max_m_s: float) -> DescentConfig:
    """The law with its extra speed high up held to the autopilot's own descent limit, but never
    below `rate_m_s`, the paper's rate. riskland commands attitude and thrust, which that limit
    does not govern, but the autopilot's height estimate and land detector are tuned to it:
    PX4 SIH, after a descent at 3.3 m/s, disarmed the vehicle while it read 1 m above home."""
    return replace(config, fast_rate_m_s=max(config.rate_m_s, min(config.fast_rate_m_s, autopilot_max_m_s)))


class DescentLaw:
    """z_d ← z_d − Δz while consistent, never more than `max_lead_m` below the vehicle; and
    pulled up to within `hold_lead_m` of it the moment it is not, so a lost spot stops the
    descent near where the vehicle is, instead of letting it sink on the whole lead towards the
    spot it no longer trusts."""

    def __init__(self, rate_m_s: float, max_lead_m: float, hold_lead_m: float = 0.0) -> None:
        self.rate_m_s = rate_m_s
        self.max_lead_m = max_lead_m
        self.hold_lead_m = hold_lead_m
        self.target_m = 0.0
        self._last_t: float | None = None

    @classmethod
    def from_config(cls, config: DescentConfig) -> DescentLaw:
        return cls(config.rate_m_s, config.max_lead_m, config.hold_lead_m)

    def reset(self, altitude_m: float, t: float) -> None:
        self.target_m = altitude_m
        self._last_t = t

    def update(self, consistent: bool, altitude_m: float, t: float, rate_m_s: float | None = None) -> float:
        """z_d now; `rate_m_s` (default: the law's own) is this step's Δz per second."""
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        if consistent:
            # The lead limit only ever slows the drop; it never raises the target.
            floor = min(self.target_m, altitude_m - self.max_lead_m)
            self.target_m = max(self.target_m - (self.rate_m_s if rate_m_s is None else rate_m_s) * dt, floor)
        else:
            self.target_m = max(self.target_m, altitude_m - self.hold_lead_m)
        return self.target_m

    def raise_by(self, step_m: float, ceiling_m: float) -> float:
        self.target_m = min(self.target_m + step_m, ceiling_m)
        return self.target_m
