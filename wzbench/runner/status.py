"""Route statuses, defined once: the outcome (Perfect / Completed / Failed) and the failure reason, as Bench2Drive
writes them into a record's ``status`` text (``"Failed - Agent deviated from the route"``); docs/running.md lists
what each reason means and who is at fault.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

FAILED_PREFIX = "Failed - "


class Outcome(str, Enum):
    PERFECT = "Perfect"  # target reached, no scored infraction
    COMPLETED = "Completed"  # target reached with infractions
    FAILED = "Failed"


class Failure(str, Enum):
    """Why a route ended before its target: the criteria's reasons, then the faults of agent and harness."""

    DEVIATED = "Agent deviated from the route"
    BLOCKED = "Agent got blocked"
    TIMED_OUT = "Agent timed out"
    TICK_RUNTIME = "TickRuntime"
    AGENT_CRASHED = "Agent crashed"
    AGENT_SETUP = "Agent couldn't be set up"
    SENSORS_INVALID = "Agent's sensors were invalid"
    SIM_CRASHED = "Simulation crashed"  # the harness's fault: the executors re-run the route under its seed


@dataclass(frozen=True)
class RouteStatus:
    """A record's status: the outcome and, for a failed route, its reason (`detail` keeps an unknown reason's text
    from older or foreign results)."""

    outcome: Outcome
    failure: Failure | None = None
    detail: str = ""

    @classmethod
    def of(cls, target_reached: bool, scored_infractions: int, failure: Failure | str | None) -> "RouteStatus":
        if target_reached:
            return cls(Outcome.COMPLETED if scored_infractions > 0 else Outcome.PERFECT)
        return cls.failed(failure)

    @classmethod
    def failed(cls, failure: Failure | str | None) -> "RouteStatus":
        if not failure:
            return cls(Outcome.FAILED)
        try:
            return cls(Outcome.FAILED, Failure(failure))
        except ValueError:
            return cls(Outcome.FAILED, None, str(failure))

    @classmethod
    def parse(cls, text: str) -> "RouteStatus":
        """A record's status text -> RouteStatus (ValueError for text that is no route status)."""
        if text.startswith(FAILED_PREFIX):
            return cls.failed(text[len(FAILED_PREFIX):])
        return cls(Outcome(text))

    @property
    def text(self) -> str:
        reason = self.failure.value if self.failure is not None else self.detail
        return f"{FAILED_PREFIX}{reason}" if self.outcome is Outcome.FAILED and reason else self.outcome.value

    @property
    def reached(self) -> bool:
        return self.outcome is not Outcome.FAILED

    @property
    def crashed(self) -> bool:
        return self.failure is Failure.SIM_CRASHED

    @property
    def rejected(self) -> bool:
        return self.failure is Failure.SENSORS_INVALID


def is_crashed_text(text: str) -> bool:
    """Whether a status text is a simulator crash (False for text that is no route status)."""
    try:
        return RouteStatus.parse(text).crashed
    except ValueError:
        return False
