"""One route, start to end: compile the world, set the agent up, tick at 20 Hz, evaluate, build the record.

Faults are attributed by where they happen: anything raised by the agent (constructor, sensors(), setup(),
run_step(), an invalid Control, or a call that overruns its time limit) is the agent's; anything raised by the
simulator or the harness is `Simulation crashed`, which the executors re-run under the same seed.
"""
from __future__ import annotations

import copy
import hashlib
import math
import signal
import struct
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from wzbench.agent import (AgentSpec, SensorError, make_route_plan, provenance_of, track_of, validate_sensors)
from wzbench.control import Control
from wzbench.errors import AgentFault
from wzbench.runner import criteria as C
from wzbench.runner.observe import Observer
from wzbench.runner.recording import Recorder
from wzbench.runner.route import LaneIndex, RouteGeometry
from wzbench.runner.b2d import B2DRecorder, route_efficiency, route_smoothness
from wzbench.runner.scoring import make_record
from wzbench.runner.workzone import WorkZoneMetrics

DT = 0.05
TICK_HZ = 20.0

# phases published to the parent's watchdog
PHASE_IDLE, PHASE_SIM, PHASE_SETUP, PHASE_AGENT = 0.0, 1.0, 2.0, 3.0


@dataclass
class RouteTask:
    """Everything a worker needs to run one (route, repetition); plain data, picklable."""

    route_id: int
    repetition: int
    seed: int
    layout_path: str
    scenario_name: str
    town: str
    weather_id: str
    weather: dict
    agent: AgentSpec
    agent_config: dict = field(default_factory=dict)
    tick_cap: int = C.DEFAULT_TICK_CAP
    agent_timeout: float = 60.0  # s per run_step
    setup_timeout: float = 300.0  # s for construction + sensors() + setup()
    videos: str = "none"  # none | failed | all
    video_dir: str | None = None
    run_dir: str | None = None  # where <save_name>/metric_info.json goes (wzbench.runner.b2d); None: nowhere
    layout_id: str = ""
    family: str = ""
    device_type: str = ""
    attempt: int = 1

    @property
    def key(self) -> str:
        return f"RouteScenario_{self.route_id}_rep{self.repetition}"


class AgentTimeout(BaseException):
    """Raised inside an agent call that overran its limit (BaseException: agents cannot swallow it)."""


class Heartbeat:
    """Phase and progress published to a watchdog (shared memory in a pool worker, no-op otherwise)."""

    def __init__(self, shared=None):
        self.shared = shared  # RawArray('d', 4): phase, phase start, last beat, tick

    def phase(self, p: float) -> None:
        if self.shared is not None:
            now = time.monotonic()
            self.shared[0], self.shared[1], self.shared[2] = p, now, now

    def beat(self, tick: int) -> None:
        if self.shared is not None:
            self.shared[2] = time.monotonic()
            self.shared[3] = tick


class _Limit:
    """Wall-clock limit on an agent call via SIGALRM (main thread only; elsewhere the parent watchdog acts)."""

    def __init__(self):
        self.usable = threading.current_thread() is threading.main_thread() and hasattr(signal, "setitimer")
        self._old = None

    def __enter__(self):
        if self.usable:
            self._old = signal.signal(signal.SIGALRM, self._fire)
        return self

    def __exit__(self, *exc):
        if self.usable:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old or signal.SIG_DFL)

    @staticmethod
    def _fire(signum, frame):
        raise AgentTimeout()

    def call(self, seconds: float, fn, *args):
        if not self.usable or not seconds or seconds <= 0:
            return fn(*args)
        signal.setitimer(signal.ITIMER_REAL, seconds)
        try:
            return fn(*args)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)


def _fault_text(exc: BaseException) -> str:
    if isinstance(exc, AgentTimeout):
        return "timed out"
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"[:500]


def _as_control(value) -> Control:
    if isinstance(value, Control):
        return value.validated()
    raise AgentFault(f"run_step must return wzbench.control.Control, got {type(value).__name__}")


class TrajectoryHash:
    """sha256 over every tick's ego state and applied control (float64, little endian), then the world hash."""

    _fmt = struct.Struct("<q7d")

    def __init__(self):
        self.h = hashlib.sha256()

    def update(self, tick: int, ego, control: Control) -> None:
        self.h.update(self._fmt.pack(tick, ego.x, ego.y, ego.yaw, ego.speed, control.throttle, control.steer,
                                     control.brake))

    def finish(self, world_hash: str | None) -> str:
        if world_hash:
            self.h.update(world_hash.encode())
        return self.h.hexdigest()


def fault_record(task: RouteTask, reason: str, fault: str, route_length: float = 0.0,
                 duration_system: float = 0.0, ticks: int = 0) -> dict:
    """Record for a route that ended without its own record (set-up failure, crash before the first tick, a
    worker killed by the watchdog or dead): `ticks` and `duration_system` say how far it ran."""
    return make_record(route_id=task.route_id, repetition=task.repetition, scenario_name=task.scenario_name,
                       weather_id=task.weather_id, town=task.town, infractions={}, rc=0.0, outside_pct=0.0,
                       target_reached=False, failure=reason, route_length=route_length, duration_game=ticks * DT,
                       duration_system=duration_system, extras=_extras(task, {}, None, 0.0, ticks, fault, None))


def _extras(task: RouteTask, work_zone: dict, traj_hash: str | None, outside_pct: float, ticks: int, fault: str,
            video: str | None, track: str | None = None, timing: dict | None = None) -> dict:
    return {
        "layout_id": task.layout_id,
        "family": task.family,
        "device_type": task.device_type,
        "repetition": task.repetition,
        "seed": task.seed,
        "track": track,
        "ticks": ticks,
        "outside_route_lanes_pct": round(outside_pct, 3),
        "work_zone": work_zone,
        "fault": fault,
        "attempts": task.attempt,
        "video": video,
        "trajectory_hash": traj_hash,
        "timing": timing,  # wall clock (not deterministic): decisions, mean ms per decision in sensors / run_step
    }


def run_route(task: RouteTask, heartbeat: Heartbeat | None = None) -> tuple[dict, dict]:
    """Run one route; returns (record, info) where info = {"sensors": [types], "track": str, "provenance": dict
    or None (the agent's, after set-up)}."""
    from wzbench import sim
    from wzbench.scenarios.layout_io import load_layout

    hb = heartbeat or Heartbeat()
    wall0 = time.perf_counter()
    info: dict = {"sensors": [], "track": None, "provenance": None}
    hb.phase(PHASE_SIM)
    try:
        layout = load_layout(task.layout_path)
        world = sim.compile(layout, task.seed, weather=task.weather_id)
        route = RouteGeometry.from_layout(layout)
        lanes = LaneIndex.from_layout(layout)
        evaluator = C.Evaluator(route, lanes, task.tick_cap)
        zone = WorkZoneMetrics(layout, route, world.devices, lambda: world.devices)
        b2d = B2DRecorder(layout.route.waypoints)  # Bench2Drive's metric_info.json and min-speed events
        plan = make_route_plan(layout.route.waypoints, layout.route.commands, map_lanes=layout.road.lanes)
    except Exception as exc:  # harness / simulator fault
        return fault_record(task, C.SIM_CRASHED, _fault_text(exc), duration_system=time.perf_counter() - wall0), info

    limit = _Limit()
    agent = None
    with limit:
        # ---- set-up: construct, sensors, setup -------------------------------------------------------------
        hb.phase(PHASE_SETUP)
        reason, fault = None, ""
        t_setup = time.perf_counter()
        remaining = lambda: max(0.001, task.setup_timeout - (time.perf_counter() - t_setup))  # noqa: E731
        try:
            cls = task.agent.load_class()
            _single_threaded_torch()
            agent = limit.call(remaining(), cls)
            track = track_of(agent)
            info["track"] = track
            raw_specs = limit.call(remaining(), agent.sensors)
            try:
                specs = validate_sensors(raw_specs, track)
            except SensorError as exc:
                reason, fault = C.SENSORS_INVALID, str(exc)
                specs = []
            info["sensors"] = [s.type for s in specs]
            if reason is None:
                config = copy.deepcopy(dict(task.agent_config))  # the route's own: nothing shared across routes
                config.setdefault("seed", task.seed)
                config.setdefault("route_id", task.route_id)
                config.setdefault("weather_id", task.weather_id)
                limit.call(remaining(), agent.setup, plan, config)
                hz = float(getattr(agent, "decision_hz", TICK_HZ) or TICK_HZ)
                if not (math.isfinite(hz) and 0 < hz <= TICK_HZ):
                    raise ValueError(f"decision_hz must be in (0, {TICK_HZ:g}], got {hz!r}")
                every = max(1, int(round(TICK_HZ / hz)))
                info["provenance"] = provenance_of(agent)
        except AgentTimeout:
            reason, fault = C.AGENT_SETUP, f"set-up took longer than {task.setup_timeout:g} s"
        except (Exception, SystemExit) as exc:  # an agent calling sys.exit() is still only the agent's fault
            reason, fault = C.AGENT_SETUP, _fault_text(exc)
        if reason is None:
            hb.phase(PHASE_SIM)
            try:
                observer = Observer(specs, world, layout, task.weather_id, task.seed)
            except SensorError as exc:
                reason, fault = C.SENSORS_INVALID, str(exc)
            except Exception as exc:
                reason, fault = C.SIM_CRASHED, _fault_text(exc)
        if reason is not None:
            _destroy(agent, limit, task)
            rec = fault_record(task, reason, fault, route.length, time.perf_counter() - wall0)
            rec["track"] = info["track"]
            return rec, info

        # ---- tick loop --------------------------------------------------------------------------------------
        hasher = TrajectoryHash()
        recorder = Recorder.start(task, world, specs)  # None unless --videos failed|all (runner/recording.py)
        control = Control()
        notes: list[str] = []  # non-fatal problems, appended to the record's fault text
        tick = 0
        decisions, t_sensors, t_agent = 0, 0.0, 0.0
        while True:
            if tick % every == 0:
                hb.phase(PHASE_SIM)
                t0 = time.perf_counter()
                try:
                    obs = observer.observe(tick, tick * DT)
                except Exception as exc:
                    evaluator.abort(C.SIM_CRASHED)
                    fault = _fault_text(exc)
                    break
                hb.phase(PHASE_AGENT)
                t1 = time.perf_counter()
                try:
                    control = _as_control(limit.call(task.agent_timeout, agent.run_step, obs, tick * DT))
                    decisions += 1
                    t_sensors += t1 - t0
                    t_agent += time.perf_counter() - t1
                except AgentTimeout:
                    evaluator.abort(C.AGENT_CRASHED)
                    fault = f"run_step took longer than {task.agent_timeout:g} s"
                    break
                except (Exception, SystemExit) as exc:
                    evaluator.abort(C.AGENT_CRASHED)
                    fault = _fault_text(exc)
                    break
                hb.phase(PHASE_SIM)
                if recorder is not None:
                    recorder.decision(tick, agent, obs)
            try:
                events = world.step(control)
                tick += 1
                ego = world.ego
                hasher.update(tick, ego, control)
                x, y, yaw, speed = ego.x, ego.y, ego.yaw, ego.speed
                done = evaluator.step(tick, tick * DT, x, y, yaw, speed, events)
                zone.update(DT, x, y, yaw, speed, evaluator.moved, evaluator.completion.index, events,
                            ego.length, ego.width)
                b2d.update(tick, x, y, yaw, speed, [v.speed for v in world.traffic])
            except Exception as exc:
                evaluator.abort(C.SIM_CRASHED)
                fault = _fault_text(exc)
                break
            if recorder is not None:  # reads the world only: trajectories are the same without it
                recorder.tick(tick, world, events, done)
            hb.beat(tick)
            if done:
                break
        hb.phase(PHASE_SIM)
        destroy_fault = _destroy(agent, limit, task)
        if destroy_fault:
            notes.append(f"destroy(): {destroy_fault}")
        try:
            observer.close()
        except Exception as exc:  # freeing GL objects must not cost the record
            notes.append(f"sensor release: {_fault_text(exc)}")

    try:
        world_hash = world.state_hash()
    except Exception:
        world_hash = None
    target = evaluator.completion.completed
    infractions = evaluator.infractions()
    infractions["min_speed_infractions"] = b2d.min_speed_events()  # unused in the driving score (Bench2Drive)
    video = None
    failed = not target
    if recorder is not None:  # never loses the record: its problems become notes
        video = recorder.finish(failed, task.videos)
        notes += recorder.notes
    fault = "; ".join(([fault] if fault else []) + notes)
    n = max(decisions, 1)
    timing = {"decisions": decisions, "sensor_ms": round(1e3 * t_sensors / n, 3),
              "agent_ms": round(1e3 * t_agent / n, 3)}
    extras = _extras(task, zone.result(), hasher.finish(world_hash), evaluator.outside.percentage, tick, fault,
                     video, info["track"], timing)
    rec = make_record(route_id=task.route_id, repetition=task.repetition, scenario_name=task.scenario_name,
                      weather_id=task.weather_id, town=task.town, infractions=infractions,
                      rc=evaluator.completion.percentage, outside_pct=evaluator.outside.percentage,
                      target_reached=target, failure=None if target else evaluator.failure,
                      route_length=route.length, duration_game=tick * DT,
                      duration_system=time.perf_counter() - wall0, extras=extras)
    info_rows = list(b2d.records.values())
    rec["bench2drive"] = {"efficiency": route_efficiency(infractions["min_speed_infractions"]),
                          "smoothness": route_smoothness(info_rows) if len(info_rows) >= 3 else None}
    if task.run_dir:
        try:
            b2d.write(Path(task.run_dir) / rec["save_name"])
        except OSError as exc:  # a convenience file: the record stands without it
            rec["fault"] = "; ".join(filter(None, [rec.get("fault"), f"metric_info.json: {exc}"]))
    return rec, info


def _single_threaded_torch() -> None:
    """One route = one core: limit torch's intra-op threads if the agent brought torch in (torch is optional)."""
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def _destroy(agent, limit: _Limit, task: RouteTask) -> str:
    if agent is None or not hasattr(agent, "destroy"):
        return ""
    try:
        limit.call(task.setup_timeout, agent.destroy)
    except AgentTimeout:
        return "timed out"
    except (Exception, SystemExit) as exc:
        return _fault_text(exc)
    return ""
