"""When riskland may take a vehicle it does not hold: never for a reason it cannot serve, and
never one it has just let go of while the cause still holds.

- A lost position estimate is a reason riskland cannot serve without vision: its spot, its
  memory and its controllers are placed by the autopilot's position. While the autopilot reports
  the position lost, no trigger takes the vehicle (`vision_serves_position_loss` lifts this once
  vision places the vehicle instead).
- Once riskland has let go in the air (ABORT, HANDBACK), the autopilot's own states, texts and
  modes no longer take the vehicle until it has stood on the ground. Those are the autopilot's
  failsafe flying the vehicle riskland gave it, or the pilot's hand: taking it back is fighting
  them. On PX4 with the GPS cut, a system_status that toggles CRITICAL otherwise re-took the
  vehicle every 3 s for 40 s. The operator's trigger command still counts: a person decided.

Pure: triggers and states in, a refusal out.
"""

from __future__ import annotations

from dataclasses import dataclass

from riskland.vehicle.triggers import Trigger

POSITION_REFUSAL = "the autopilot has lost its position estimate, and riskland cannot land without one"


@dataclass
class RetakeGuard:
    vision_serves_position_loss: bool = False
    released: str | None = None  # why riskland let go, while the vehicle has stayed in the air since

    def let_go(self, why: str) -> None:
        self.released = why

    def on_ground(self) -> None:
        self.released = None

    def refusal(self, trigger: Trigger | None, position_lost: str | None) -> str | None:
        """Why `trigger` may not take the vehicle (None: a resumption, no trigger), or None."""
        if position_lost is not None and not self.vision_serves_position_loss:
            return f"{POSITION_REFUSAL} ({position_lost})"
        if self.released is not None and trigger is not None and trigger.command is None:
            return f"riskland let go of this flight ({self.released}); only an operator's trigger command takes it again before it lands"
        return None
