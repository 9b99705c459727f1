"""One emergency, from its trigger to the lander's last state, and the landing record it leaves.

The daemon hands each lander decision here with the telemetry of that step; at the end,
`summary` gives the record `landing-<UTC time>.json` holds: the keys of `riskland demo`'s
`summary.json`, plus the trigger, the takeover latency and the autopilot. Pure: times in,
a dict out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from riskland.control.lander import TERMINAL, Event, LanderDecision, State
from riskland.emulation.truth import TouchdownTruth
from riskland.telemetry import Telemetry


def _cm(value: float | None) -> float | None:
    return None if value is None else round(value, 2)


@dataclass
class Episode:
    t_trigger: float
    trigger: dict[str, object]  # kind, source, detail
    autopilot: str
    start: Telemetry | None
    t_offboard: float | None = None
    t_touchdown: float | None = None
    touchdown: Telemetry | None = None
    frames: int = 0
    steps: int = 0
    final: LanderDecision | None = None
    warm_memory: dict[str, float] | None = None  # what the memory held at the trigger (None: cold start)
    resumed_from: dict[str, object] | None = None  # the emergency a killed process left, when this one resumed it
    notes: list[str] = field(default_factory=list)
    track: list[tuple[float, float, float, float]] = field(default_factory=list)  # t, north, east, altitude

    def observe(self, decision: LanderDecision, telemetry: Telemetry | None) -> None:
        self.steps += 1
        self.frames += decision.frame is not None
        if telemetry is not None and telemetry.problem() is None and (not self.track or self.track[-1][0] < telemetry.t):
            self.track.append((telemetry.t, telemetry.north_m, telemetry.east_m, telemetry.altitude_m))
        if decision.event is Event.OFFBOARD_CONFIRMED and self.t_offboard is None:
            self.t_offboard = decision.t
        if decision.state is State.LANDED and self.t_touchdown is None:
            self.t_touchdown, self.touchdown = decision.t, telemetry
        if decision.state in TERMINAL:
            self.final = decision

    def summary(self, truth: TouchdownTruth | None, judged: bool, true_ne: tuple[float, float] | None = None) -> dict[str, object]:
        """`truth`: what the touchdown hit, when there are labels to judge it by (`judged`);
        `true_ne`: where the vehicle really touched down, where a simulator says."""
        landed = self.touchdown is not None
        final = self.final
        touchdown = [_cm(self.touchdown.north_m), _cm(self.touchdown.east_m)] if landed else None
        real = None
        if landed and true_ne is not None:
            error = math.hypot(true_ne[0] - self.touchdown.north_m, true_ne[1] - self.touchdown.east_m)
            real = {"true_touchdown_xy_m": [_cm(true_ne[0]), _cm(true_ne[1])], "position_error_m": _cm(error)}
        # With labels to judge by, anything but a touchdown clear of hazards is a failure.
        success = bool(truth is not None and truth.success) if judged else None
        start = self.start
        return {
            "landed": landed,
            "touchdown_xy_m": touchdown,
            **(real or {}),
            "time_s": None if self.t_touchdown is None else round(self.t_touchdown - self.t_trigger, 3),
            "frames": self.frames,
            "success": success,
            "nearest_hazard_m": _cm(truth.nearest_hazard_m) if truth is not None else None,
            "touchdown_level": truth.risk_at_point if truth is not None else None,
            "final_state": final.state.value if final else None,
            "reason": final.reason if final else None,
            "wall_s": round(final.t - self.t_trigger, 3) if final else None,
            "steps": self.steps,
            "trigger": self.trigger,
            "takeover_latency_s": None if self.t_offboard is None else round(self.t_offboard - self.t_trigger, 3),
            "autopilot": self.autopilot,
            "start_m": None if start is None else {"north": _cm(start.north_m), "east": _cm(start.east_m), "altitude": _cm(start.altitude_m)},
            "warm_memory": self.warm_memory,
            "resumed_from": self.resumed_from,
            "notes": self.notes,
        }
