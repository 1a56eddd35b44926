"""The agent contract: the :class:`Agent` protocol the loader checks, :class:`BaseAgent`, and what the harness reads
from an agent (track, decision rate, provenance). docs/contracts.md describes it in full.

An agent is any class whose instances have::

    track: str                     # SENSORS (default) or MAP (privileged ground truth allowed)
    decision_hz: float             # optional, 20 (every tick) by default; 10 -> called every other tick; (0, 20]
    sensors() -> list[SensorSpec | dict]
    setup(plan: RoutePlan, config: dict) -> None
    run_step(obs: Observation, timestamp: float) -> wzbench.control.Control
    destroy() -> None              # optional

and, as optional classmethods: ``from_config(config)`` (build the agent from its one config dict; without it the
class is called with no arguments), ``check_config(config)`` (run once before any route, raises InputError) and
``weights_files(config)`` (the files it drives with, recorded with their sha256 in the run's provenance).
"""
from __future__ import annotations

import inspect
import json
import math
import numbers
from typing import Protocol, runtime_checkable

from wzbench.api.observation import Observation
from wzbench.api.route_plan import RoutePlan
from wzbench.api.sensors import SENSORS, SPEEDOMETER, SensorSpec
from wzbench.clock import TICK_HZ
from wzbench.control import Control

PROVENANCE_LIMIT = 4096  # bytes of JSON an agent's provenance may take in each route record
REQUIRED_METHODS = ("sensors", "setup", "run_step")  # destroy() is optional: nothing to release is the default


@runtime_checkable
class Agent(Protocol):
    """What the harness calls on an agent (checked by :func:`contract_problem` when the class is loaded)."""

    def sensors(self) -> list: ...

    def setup(self, plan: RoutePlan, config: dict) -> None: ...

    def run_step(self, obs: Observation, timestamp: float) -> Control: ...

    def destroy(self) -> None: ...


class BaseAgent:
    """Convenience base: SENSORS track, called every tick, speedometer only, nothing to destroy."""

    track = SENSORS
    decision_hz = TICK_HZ

    @classmethod
    def from_config(cls, config: dict) -> "BaseAgent":
        """Build the agent from its config dict (the same dict setup() receives); this default ignores it."""
        return cls()

    def sensors(self) -> list:
        return [SensorSpec(SPEEDOMETER, "speed")]

    def setup(self, plan: RoutePlan, config: dict) -> None:
        self.plan = plan
        self.config = dict(config)

    def run_step(self, obs: Observation, timestamp: float) -> Control:  # pragma: no cover - abstract
        raise NotImplementedError

    def destroy(self) -> None:
        pass


def contract_problem(cls) -> str | None:
    """Why `cls` cannot be an agent class (a missing or non-callable method of the protocol), or None."""
    if not isinstance(cls, type):
        return f"{cls!r} is not a class"
    for name in REQUIRED_METHODS:
        if not callable(getattr(cls, name, None)):
            return f"class {cls.__name__} has no {name}() method (required: {', '.join(REQUIRED_METHODS)})"
    for name in ("destroy", "from_config", "check_config", "weights_files"):
        value = getattr(cls, name, None)
        if value is not None and not callable(value):
            return f"class {cls.__name__}: {name} must be callable, got {type(value).__name__}"
    if not isinstance(inspect.getattr_static(cls, "decision_hz", None), property):  # a property: checked per route
        problem = decision_hz_problem(getattr(cls, "decision_hz", TICK_HZ))
        if problem:
            return f"class {cls.__name__}: {problem}"
    return None


def decision_hz_problem(hz) -> str | None:
    """Why `hz` cannot be a decision rate (a real number in (0, TICK_HZ] decisions per second), or None."""
    if isinstance(hz, bool) or not isinstance(hz, numbers.Real) or not (math.isfinite(hz) and 0 < hz <= TICK_HZ):
        return f"decision_hz must be a number in (0, {TICK_HZ:g}] (decisions per second), got {hz!r}"
    return None


def construct_agent(cls, config: dict):
    """A new agent from its class and config dict: ``cls.from_config(config)`` if the class has it, else ``cls()``."""
    factory = getattr(cls, "from_config", None)
    return factory(config) if factory is not None else cls()


def track_of(agent) -> str:
    return getattr(agent, "track", SENSORS)


def decision_every(agent) -> int:
    """Ticks between two run_step calls from the agent's `decision_hz` (ValueError for anything but a number in
    (0, TICK_HZ]; 0 or None never mean every tick: leave the attribute out for that)."""
    hz = getattr(agent, "decision_hz", TICK_HZ)
    problem = decision_hz_problem(hz)
    if problem:
        raise ValueError(problem)
    return max(1, int(round(TICK_HZ / float(hz))))


def provenance_of(agent) -> dict | None:
    """What the agent says it ran with (e.g. {"weights": .., "weights_sha256": ..}), read after setup() and kept
    in every route record as `agent_provenance`: a JSON object of at most 4 kB, else nothing is recorded (an
    optional attribute never fails a route)."""
    try:
        prov = getattr(agent, "provenance", None)  # a property may compute it
        if callable(prov):
            prov = prov()
    except Exception:  # noqa: BLE001 - optional metadata never fails a route
        return None
    return plain_provenance(prov)


def plain_provenance(prov, allow_nan: bool = True) -> dict | None:
    """`prov` as a plain JSON object of at most PROVENANCE_LIMIT bytes, else None (also how the judge checks a
    provenance an agent host sends, with `allow_nan=False`: a host never sends NaN)."""
    if not isinstance(prov, dict):
        return None
    try:
        text = json.dumps(prov, sort_keys=True, allow_nan=allow_nan)
    except (TypeError, ValueError):
        return None
    return json.loads(text) if len(text) <= PROVENANCE_LIMIT else None
