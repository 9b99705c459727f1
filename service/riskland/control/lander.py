"""The lander: an explicit state machine driving the risk pipeline and the controllers.

Each `step` takes everything it needs, the time included, and returns a `LanderDecision`: the
state, the event that fired, the command for the vehicle layer, the setpoint and the frame's
assessment. It does no I/O and reads no clock, so the daemon drives it from real time and the
emulator from simulated time.

The transitions are data (`TRANSITIONS`). Each step works out which events hold, then fires the
first one, in `EVENT_PRIORITY` order, that the current state has a transition for. Safety events
(cancel, lost telemetry, pilot takeover, lost camera) come before progress events.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from riskland.config import Config
from riskland.control.descent import DescentLaw, descent_rate, sink_limit_m_s
from riskland.control.pid import AltitudeController, HorizontalController
from riskland.control.setpoint import Setpoint
from riskland.errors import InvalidInputError
from riskland.geometry import CameraModel, Pose
from riskland.risk.pipeline import FrameAssessment, RiskPipeline
from riskland.risk.surface import HeightSummary, SurfaceMemory, SurfaceSample
from riskland.telemetry import FlightMode, Telemetry


class State(str, Enum):
    STANDBY = "STANDBY"
    TAKEOVER = "TAKEOVER"
    SEARCH = "SEARCH"
    DESCEND = "DESCEND"
    TOUCHDOWN = "TOUCHDOWN"
    LANDED = "LANDED"
    HANDBACK = "HANDBACK"
    ABORT = "ABORT"


class Event(str, Enum):
    FAILSAFE = "failsafe"
    OFFBOARD_CONFIRMED = "offboard_confirmed"
    TAKEOVER_TIMEOUT = "takeover_timeout"
    CANCEL = "operator_cancel"
    TELEMETRY_LOST = "telemetry_lost"
    POSITION_LOST = "position_lost"  # the autopilot no longer knows where the vehicle is: no spot can be placed
    PILOT_TAKEOVER = "pilot_takeover"
    FRAME_TIMEOUT = "frame_timeout"
    TOUCHED_DOWN = "touched_down"
    FINAL_ALTITUDE = "final_altitude"
    SPOT_LOST = "spot_lost"
    SPOT_CONSISTENT = "spot_consistent"
    SEARCH_TIMEOUT = "search_timeout"
    NO_SAFE_SPOT = "no_safe_spot"  # the view has offered no safe spot for lander.no_safe_spot_s
    VISION_BLIND = "vision_blind"  # on vision, which has read no ground for odometry.max_blind_s: down where it is


class Command(str, Enum):
    """What the vehicle layer must do now, besides streaming the setpoint (if any)."""

    NONE = "none"
    START_OFFBOARD = "start_offboard"
    LAND = "land"
    HOLD = "hold"
    RELEASE = "release"
    DISARM = "disarm"  # on the ground after its own touchdown: no land mode is there to disarm it


_ACTIVE_SAFETY = {Event.CANCEL: State.HANDBACK, Event.TELEMETRY_LOST: State.ABORT, Event.POSITION_LOST: State.ABORT}
_FLYING_SAFETY = {**_ACTIVE_SAFETY, Event.PILOT_TAKEOVER: State.HANDBACK, Event.FRAME_TIMEOUT: State.ABORT}

TRANSITIONS: dict[State, dict[Event, State]] = {
    State.STANDBY: {Event.FAILSAFE: State.TAKEOVER},
    State.TAKEOVER: {**_ACTIVE_SAFETY, Event.TAKEOVER_TIMEOUT: State.ABORT, Event.OFFBOARD_CONFIRMED: State.SEARCH},
    State.SEARCH: {
        **_FLYING_SAFETY,
        Event.TOUCHED_DOWN: State.LANDED,
        Event.VISION_BLIND: State.TOUCHDOWN,
        Event.SPOT_CONSISTENT: State.DESCEND,
        # The no-spot policy acts inside SEARCH: it either accepts the best spot or climbs.
        Event.SEARCH_TIMEOUT: State.SEARCH,
        Event.NO_SAFE_SPOT: State.SEARCH,
    },
    State.DESCEND: {
        **_FLYING_SAFETY,
        Event.TOUCHED_DOWN: State.LANDED,
        Event.VISION_BLIND: State.TOUCHDOWN,
        Event.FINAL_ALTITUDE: State.TOUCHDOWN,
        Event.SPOT_LOST: State.SEARCH,
    },
    # The autopilot's land mode flies this part; lost telemetry is its business, not an abort.
    State.TOUCHDOWN: {Event.CANCEL: State.HANDBACK, Event.PILOT_TAKEOVER: State.HANDBACK, Event.TOUCHED_DOWN: State.LANDED},
    State.LANDED: {},
    State.HANDBACK: {},
    State.ABORT: {},
}

EVENT_PRIORITY: tuple[Event, ...] = (
    Event.CANCEL,
    Event.TELEMETRY_LOST,
    Event.POSITION_LOST,
    Event.PILOT_TAKEOVER,
    Event.FRAME_TIMEOUT,
    Event.TAKEOVER_TIMEOUT,
    Event.TOUCHED_DOWN,
    Event.VISION_BLIND,
    Event.FINAL_ALTITUDE,
    Event.OFFBOARD_CONFIRMED,
    Event.SPOT_LOST,
    Event.SPOT_CONSISTENT,
    Event.SEARCH_TIMEOUT,
    Event.NO_SAFE_SPOT,
    Event.FAILSAFE,
)

CONTROLLING = frozenset({State.TAKEOVER, State.SEARCH, State.DESCEND})
"""States in which riskland holds (or is taking) offboard control and streams setpoints."""
TERMINAL = frozenset(s for s, out in TRANSITIONS.items() if not out)

MODE_COMMAND = {"land": Command.LAND, "hold": Command.HOLD}

CLIMB_ARRIVED_M = 1.0
"""A climb counts as arrived within this of its altitude target."""

GROUND_WINDOW_S = 2.0
GROUND_SINK_SHARE = 0.3
"""Its own touchdown has met the ground once, over the last GROUND_WINDOW_S of sinking at
`lander.touchdown_rate_m_s`, the altitude fell by less than this share of what that sink
covers. Without a position no autopilot may report its landing: PX4's land detector wants a
still vertical and horizontal velocity, and a barometer alone and dead reckoning give neither.
In the air, a vehicle that is told to sink and does not is pushed down harder until it does;
the barometer's noise on the ground (PX4 SIH: ±0.5 m/s) moves it far less than the sink."""


def mermaid_diagram() -> str:
    """The transition table as a Mermaid state diagram (docs/method.md shows this)."""
    lines = ["stateDiagram-v2", "    [*] --> STANDBY"]
    for source, transitions in TRANSITIONS.items():
        for event, target in transitions.items():
            lines.append(f"    {source.value} --> {target.value}: {event.value}")
    lines += [f"    {s.value} --> [*]" for s in State if s in TERMINAL]
    return "\n".join(lines)


@dataclass(frozen=True)
class RiskFrame:
    """A risk image (uint8 levels 0..4, the camera's size) and the pose it was seen from, with
    the surface the height cue saw in it, if it saw any."""

    t: float
    risk: np.ndarray
    pose: Pose
    surface: SurfaceSample | None = None


@dataclass(frozen=True)
class LanderInput:
    t: float
    telemetry: Telemetry | None = None
    frame: RiskFrame | None = None
    failsafe: bool = False
    cancel: bool = False
    position_lost: bool = False  # the autopilot's position estimate has failed (GPS fix, EKF flags)
    vision_position: bool = False  # the position is visual odometry's: no autopilot mode holds a spot now
    coasting: bool = False  # ... and only its guess, through frames it cannot read: steer nowhere
    vision_blind: bool = False  # ... for odometry.max_blind_s: stop steering and descend where it is


@dataclass(frozen=True)
class LanderDecision:
    """The record of one step; `riskland.records.decision_log` writes these as JSON lines."""

    t: float
    state: State
    event: Event | None
    command: Command
    setpoint: Setpoint | None
    target_ne: tuple[float, float] | None
    target_altitude_m: float | None
    frame: FrameAssessment | None
    rejected: tuple[str, ...] = ()
    reason: str = ""
    timings_ms: dict[str, float] = field(default_factory=dict)
    surface_m: float | None = None  # the surface under the target, above the datum (None: not seen, flown as the datum)
    heights: HeightSummary | None = None  # this step's frame's height estimate, where it had one


class Lander:
    def __init__(self, config: Config, camera: CameraModel, timer: Callable[[], float] = time.perf_counter) -> None:
        self.config = config
        self.pipeline = RiskPipeline(config, camera, timer)
        self.horizontal = HorizontalController(config.control)
        self.altitude = AltitudeController(config.control)
        self.descent = DescentLaw.from_config(config.descent)
        self.surface = SurfaceMemory(config.height.surface_radius_m)
        self._surface_m: float | None = None  # under the target, this step
        self._surface_at: np.ndarray | None = None  # the target it was last asked for, and its answer
        self._surface_cached: float | None = None
        self._timer = timer
        self.state = State.STANDBY
        self.reason = ""
        self._telemetry: Telemetry | None = None
        self._assessment: FrameAssessment | None = None
        self._accept_best = False
        self._commit_ne: np.ndarray | None = None
        self._t_state = 0.0
        self._t_search = 0.0
        self._t_safe_seen = 0.0  # when the view last offered a safe spot (or the search began)
        self._t_frame = 0.0
        self._yaw_hold = 0.0
        self._hold_ne = np.zeros(2)
        self._vision = False  # this step's position is visual
        self._coasting = False  # ... and a guess
        self._own_touchdown = False  # riskland flies the last metres itself (latched on entering TOUCHDOWN)
        self._sinking: list[tuple[float, float]] = []  # (t, altitude) through its own touchdown
        self.warm_frames = 0
        """Frames folded into the memory in STANDBY since the vehicle last stood on the ground."""

    # -- events -------------------------------------------------------------------------------
    def _events(self, inp: LanderInput, new_frame: FrameAssessment | None) -> set[Event]:
        lc = self.config.lander
        tel = self._telemetry
        events: set[Event] = set()
        if inp.failsafe:
            events.add(Event.FAILSAFE)
        if inp.cancel:
            events.add(Event.CANCEL)
        if inp.position_lost:
            events.add(Event.POSITION_LOST)
        if inp.vision_blind:
            events.add(Event.VISION_BLIND)
        if tel is None or inp.t - tel.t > lc.telemetry_timeout_s:
            events.add(Event.TELEMETRY_LOST)
            return events
        if tel.landed or self._met_ground(inp.t, tel):
            events.add(Event.TOUCHED_DOWN)
        if tel.mode is FlightMode.OFFBOARD:
            events.add(Event.OFFBOARD_CONFIRMED)
        elif self.state is not State.TOUCHDOWN or tel.mode is not FlightMode.LAND:
            events.add(Event.PILOT_TAKEOVER)
        if self.state is State.TOUCHDOWN and tel.mode is FlightMode.OFFBOARD:
            # The autopilot has not switched to land yet; that is not somebody else's hand.
            events.discard(Event.PILOT_TAKEOVER)
        if inp.t - self._t_state > lc.takeover_timeout_s:
            events.add(Event.TAKEOVER_TIMEOUT)
        if inp.t - self._t_frame > lc.frame_timeout_s:
            events.add(Event.FRAME_TIMEOUT)
        if self._above_surface_m(tel) <= lc.final_altitude_m:
            events.add(Event.FINAL_ALTITUDE)
        if new_frame is not None:
            events.add(Event.SPOT_CONSISTENT if self._consistent(new_frame, tel) else Event.SPOT_LOST)
        if inp.t - self._t_search > lc.search_timeout_s:
            events.add(Event.SEARCH_TIMEOUT)
        if lc.no_safe_spot_s > 0 and not self._accept_best and inp.t - self._t_safe_seen > lc.no_safe_spot_s:
            events.add(Event.NO_SAFE_SPOT)
        return events

    def _above_surface_m(self, tel: Telemetry) -> float:
        """The altitude over the surface under the target. Never over less than the datum: a
        surface read below it is a ground fit gone wrong as often as ground falling away, and the
        datum's hand-over is the one that is safe for both."""
        return tel.altitude_m - max(self._surface_m or 0.0, 0.0)

    def _surface_under_target(self, new_sample: bool) -> float | None:
        """The surface under the target, asked again only when a sample has come or the target
        has moved: most steps have neither, and a query may scan every sample kept."""
        if self.state not in CONTROLLING or not len(self.surface):
            return None
        target = self._target_ne()
        if new_sample or self._surface_at is None or not np.array_equal(target, self._surface_at):
            self._surface_at, self._surface_cached = target.copy(), self.surface.height_at(target)
        return self._surface_cached

    def _met_ground(self, t: float, tel: Telemetry) -> bool:
        """Its own touchdown has stopped sinking for GROUND_WINDOW_S (see GROUND_SINK_SHARE)."""
        if not (self.state is State.TOUCHDOWN and self._own_touchdown):
            return False
        self._sinking.append((t, tel.altitude_m))
        while len(self._sinking) > 1 and self._sinking[1][0] <= t - GROUND_WINDOW_S:
            self._sinking.pop(0)
        t0, altitude0 = self._sinking[0]
        expected = GROUND_WINDOW_S * self.config.lander.touchdown_rate_m_s
        return t - t0 >= GROUND_WINDOW_S and altitude0 - tel.altitude_m < GROUND_SINK_SHARE * expected

    def _climbing(self) -> bool:
        """A climb of the 'climb' policy is still on its way up. The no-spot wait starts over
        until it arrives: the view from below the new height is not the view the climb is for,
        and a wait shorter than the climb would otherwise stack climb on climb to the ceiling."""
        tel = self._telemetry
        climbs = self.config.lander.no_spot_policy == "climb"
        return climbs and tel is not None and self.descent.target_m - tel.altitude_m > CLIMB_ARRIVED_M

    def _consistent(self, frame: FrameAssessment, tel: Telemetry) -> bool:
        """The pipeline's verdict; once committed, only whether the vehicle is over the spot."""
        if self._commit_ne is None:
            return frame.consistent
        return float(np.hypot(tel.north_m - self._commit_ne[0], tel.east_m - self._commit_ne[1])) < self.config.stabilizer.tau_m

    def _fire(self, events: set[Event]) -> Event | None:
        transitions = TRANSITIONS[self.state]
        return next((e for e in EVENT_PRIORITY if e in events and e in transitions), None)

    # -- transitions and their actions --------------------------------------------------------
    def _begin_emergency(self, t: float) -> None:
        tel = self._telemetry
        centre = (tel.north_m, tel.east_m) if tel else (0.0, 0.0)
        self.pipeline.reset(centre, keep_memory=self.warm_frames > 0)
        if not self.warm_frames:
            self.surface.reset()
        self.horizontal.reset()
        self.altitude.reset()
        self.descent.reset(tel.altitude_m if tel else 0.0, t)
        self._assessment = None
        self._accept_best = False
        self._commit_ne = None
        self._yaw_hold = tel.yaw_rad if tel else 0.0
        self._hold_ne = np.array(centre)
        self._t_frame = t

    def _apply_search_policy(self, t: float) -> None:
        lc = self.config.lander
        self._t_search = self._t_safe_seen = t
        if lc.no_spot_policy == "climb" and self.descent.target_m < lc.ceiling_m:
            self.descent.raise_by(lc.climb_step_m, lc.ceiling_m)
        elif self._accept_best and self._assessment is not None and self._assessment.mean_ne is not None:
            # The last resort: even the best spot would not hold still under the vehicle for a
            # whole T (low down, the view is small and the choice chases its edge). Stop
            # choosing, and land on the spot p̄ is at now rather than hover until the battery is flat.
            self._commit_ne = np.array(self._assessment.mean_ne)
        else:
            # Descend on the best spot there is: consistency no longer asks for a safe spot.
            self._accept_best = True

    def _transition(self, event: Event, t: float) -> Command:
        target = TRANSITIONS[self.state][event]
        previous, self.state = self.state, target
        if target is not previous:
            self._t_state = t
        if event is Event.FAILSAFE:
            self._begin_emergency(t)
        if target is State.SEARCH and previous is not State.SEARCH:
            self._t_search = self._t_safe_seen = t
        if event in (Event.SEARCH_TIMEOUT, Event.NO_SAFE_SPOT):
            self._apply_search_policy(t)
        if target in TERMINAL or target is State.TOUCHDOWN:
            self.reason = event.value
        lc = self.config.lander
        if target is State.TAKEOVER:
            return Command.START_OFFBOARD
        if target is State.TOUCHDOWN:
            # On vision no autopilot land mode holds the spot (ArduCopter's LAND holds none
            # without GPS, PX4 refuses it): riskland sinks onto it itself.
            self._own_touchdown, self._sinking = self._vision, []
            return Command.NONE if self._own_touchdown else Command.LAND
        if target is State.LANDED and self._own_touchdown:
            return Command.DISARM
        if target is State.ABORT:
            # Without telemetry the link itself may be down: stop commanding, and leave the
            # vehicle to the autopilot's own setpoint-loss failsafe.
            return Command.RELEASE if event is Event.TELEMETRY_LOST else MODE_COMMAND[lc.abort_mode]
        if target is State.HANDBACK:
            return Command.RELEASE if event is Event.PILOT_TAKEOVER else MODE_COMMAND[lc.cancel_mode]
        return Command.NONE

    # -- control ------------------------------------------------------------------------------
    def _target_ne(self) -> np.ndarray:
        """Where the vehicle is steered: p̄, or a committed spot, or where it was taken over."""
        a = self._assessment
        if self.state is State.TAKEOVER:
            return self._hold_ne
        if self._commit_ne is not None:
            return self._commit_ne
        return np.array(a.mean_ne) if (a is not None and a.mean_ne is not None) else self._hold_ne

    def _control(self, t: float) -> tuple[Setpoint, tuple[float, float], float]:
        tel = self._telemetry
        assert tel is not None  # controlling states are left as soon as telemetry is lost
        a = self._assessment
        target_ne = self._target_ne()
        rate = None
        if self.state is State.TOUCHDOWN:
            roll, pitch = self._steer(target_ne, tel, t)
            setpoint = Setpoint.from_radians(roll, pitch, self._yaw_hold, -self.config.lander.touchdown_rate_m_s)
            return setpoint, (float(target_ne[0]), float(target_ne[1])), 0.0
        if self.state is State.DESCEND and a is not None and self._consistent(a, tel):
            # A committed spot was never found clear, so it gets the slow rate.
            rate = descent_rate(self.config.descent, self._above_surface_m(tel), a.clearance_m if self._commit_ne is None else 0.0)
        descending = rate is not None
        target_alt = self.descent.update(descending, tel.altitude_m, t, rate)
        roll, pitch = self._steer(target_ne, tel, t)
        climb = self.altitude.update(target_alt, tel.altitude_m, t, sink_limit_m_s(rate))
        setpoint = Setpoint.from_radians(roll, pitch, self._yaw_hold, climb)
        return setpoint, (float(target_ne[0]), float(target_ne[1])), target_alt

    def _steer(self, target_ne: np.ndarray, tel: Telemetry, t: float) -> tuple[float, float]:
        if self._coasting:
            return self.horizontal.hold()
        return self.horizontal.update(target_ne, np.array([tel.north_m, tel.east_m]), tel.yaw_rad, t)

    # -- the warm memory ----------------------------------------------------------------------
    def _warm(self, frame: RiskFrame | None, rejected: list[str]) -> None:
        """Beyond the paper: frames given in STANDBY fill the memory before any failsafe, so
        hazards seen on the way are known at takeover. On the ground it is forgotten, since the
        next flight may start from a new local origin."""
        tel = self._telemetry
        if tel is not None and tel.landed and self.warm_frames:
            self.pipeline.memory.reset()
            self.surface.reset()
            self.warm_frames = 0
        if frame is None:
            return
        try:
            update = self.pipeline.warm(frame.risk, frame.pose, frame.t, frame.surface)
        except InvalidInputError as err:
            rejected.append(f"frame: {err}")
        else:
            if update.accepted:
                self.warm_frames += 1
            else:
                rejected.append(f"frame: {update.reason}")

    # -- the step -----------------------------------------------------------------------------
    def step(self, inp: LanderInput) -> LanderDecision:
        rejected: list[str] = []
        self._vision, self._coasting = inp.vision_position, inp.coasting
        if inp.telemetry is not None:
            problem = inp.telemetry.problem()
            if problem:
                rejected.append(problem)
            else:
                self._telemetry = inp.telemetry

        if self.state is State.STANDBY:
            self._warm(inp.frame, rejected)
        sampled = inp.frame is not None and inp.frame.surface is not None and (self.state is State.STANDBY or self.state in CONTROLLING)
        if sampled:
            self.surface.add(inp.frame.surface)

        new_frame: FrameAssessment | None = None
        if inp.frame is not None and self.state in CONTROLLING:
            try:
                assessment = self.pipeline.step(inp.frame.risk, inp.frame.pose, inp.frame.t, not self._accept_best, inp.frame.surface)
            except InvalidInputError as err:
                rejected.append(f"frame: {err}")
            else:
                if assessment.accepted:
                    new_frame = self._assessment = assessment
                    self._t_frame = inp.t
                    if assessment.safe or self._climbing():
                        self._t_safe_seen = inp.t
                else:
                    rejected.append(f"frame: {assessment.reason}")

        self._surface_m = self._surface_under_target(sampled)
        event = self._fire(self._events(inp, new_frame))
        command = self._transition(event, inp.t) if event is not None else Command.NONE

        tick = self._timer()
        setpoint, target_ne, target_alt = (None, None, None)
        if self.state in CONTROLLING or (self.state is State.TOUCHDOWN and self._own_touchdown):
            setpoint, target_ne, target_alt = self._control(inp.t)
        timings = dict(new_frame.timings_ms) if new_frame else {}
        timings["control"] = (self._timer() - tick) * 1e3
        return LanderDecision(
            t=inp.t,
            state=self.state,
            event=event,
            command=command,
            setpoint=setpoint,
            target_ne=target_ne,
            target_altitude_m=target_alt,
            frame=new_frame,
            rejected=tuple(rejected),
            reason=self.reason,
            timings_ms=timings,
            surface_m=self._surface_m,
            heights=inp.frame.surface.summary if inp.frame is not None and inp.frame.surface is not None else None,
        )
