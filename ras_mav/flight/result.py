"""FlightResult: what `fly` returns: how the flight ended, why, and the flown verdict."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ras_mav.setpoints import SetpointStream
from ras_mav.verify import Verdict


@dataclass
class FlightResult:
    ok: bool  # flew to the end and the flown track meets the spec
    completed: bool  # the plan was streamed to its end and the stay held
    reason: str  # one line: what happened
    verdict: Verdict | None = None
    stream: SetpointStream | None = None
    persona: str = ""
    max_track_error_m: float = 0.0
    skipped_setpoints: int = 0
    send_mono_ns: list[int] = field(default_factory=list)
    flight_time_s: float = 0.0  # vehicle time from stream start to end of stay
    interrupted: bool = False
    foreign_frames: dict[int, int] = field(default_factory=dict)  # other systems', by sysid
    flown: bool = True  # the setpoint stream began (False: aborted before, nothing flown)

    @property
    def sent_setpoints(self) -> int:
        """Stream setpoints actually sent (the transit's and the plan's)."""
        return len(self.send_mono_ns)

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "flown": self.flown, "completed": self.completed,
                "reason": self.reason, "sent_setpoints": self.sent_setpoints,
                "persona": self.persona, "max_track_error_m": self.max_track_error_m,
                "skipped_setpoints": self.skipped_setpoints,
                "flight_time_s": self.flight_time_s, "interrupted": self.interrupted,
                "stretch": self.stream.stretch if self.stream else None,
                "foreign_frames": {str(k): v for k, v in self.foreign_frames.items()},
                "verdict": self.verdict.to_dict() if self.verdict else None}


def concluded(completed: bool, reason: str, verdict: Verdict | None) -> tuple[bool, str]:
    """ok and the one-line reason: a completed flight whose flown track fails the spec
    is not ok, and says which check failed first."""
    ok = completed and verdict is not None and verdict.ok  # nothing flown is never ok
    if completed and verdict is not None and not verdict.ok:
        fv = verdict.first_violation
        reason = f"flown track fails the spec: {fv.name} ({fv.detail})" if fv else reason
    return ok, reason
