"""Runner speed: microseconds per tick for a whole route (world + agent + criteria) and for the criteria alone.

    .venv/bin/python benchmarks/runner_speed.py [--route-ids 0-11]

Runs the expert in this process (no pool), then replays one recorded trajectory through the criteria and the
work-zone metrics only, so the criteria's share of a tick is visible. Prints figures; asserts nothing.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from wzbench import sim
from wzbench.api.registry import resolve_agent
from wzbench.api.route_plan import make_route_plan
from wzbench.api.sensors import validate_sensors
from wzbench.runner import criteria as C
from wzbench.clock import DT
from wzbench.runner.episode import run_route
from wzbench.runner.observe import Observer
from wzbench.runner.route import LaneIndex, RouteGeometry
from wzbench.runner.run import RunOptions, build_schedule
from wzbench.runner.workzone import WorkZoneMetrics
from wzbench.scenarios.layout_io import load_layout

ROOT = Path(__file__).resolve().parents[1]


def route_ticks(task) -> int:
    return run_route(task)[0]["ticks"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--route-ids", default="0-11")
    args = ap.parse_args()
    opts = RunOptions(agent="expert", routes=str(ROOT / "scenarios" / "workzoneplan228.xml"), route_ids=args.route_ids)
    spec = resolve_agent("expert")
    tasks, _ = build_schedule(opts, spec)
    ticks, wall = 0, 0.0
    for task in tasks:
        t0 = time.perf_counter()
        rec, _ = run_route(task)
        wall += time.perf_counter() - t0
        ticks += rec["ticks"]
    print(f"whole routes: {len(tasks)} routes, {ticks} ticks, {wall:.2f} s -> {1e6 * wall / ticks:.0f} us/tick "
          f"({ticks * DT / wall:.0f}x real time)")

    # record one trajectory, then time the criteria alone on it
    task = tasks[0]
    layout = load_layout(task.layout_path)
    world = sim.compile(layout, task.seed)
    agent = spec.load_class()()
    specs = validate_sensors(agent.sensors(), agent.track)
    agent.setup(make_route_plan(layout.route.waypoints, layout.route.commands), {})
    obs = Observer(specs, world, layout, task.weather_id, task.seed)
    states = []
    for k in range(int(route_ticks(tasks[0]))):
        events = world.step(agent.run_step(obs.observe(k, k * DT), k * DT))
        e = world.ego
        states.append((e.x, e.y, e.yaw, e.speed, events))
    route = RouteGeometry.from_layout(layout)
    lanes = LaneIndex.from_layout(layout)
    t0 = time.perf_counter()
    ev = C.Evaluator(route, lanes, 10 ** 9)
    zone = WorkZoneMetrics(layout, route, world.devices)
    for k, (x, y, yaw, v, events) in enumerate(states, 1):
        ev.step(k, k * DT, x, y, yaw, v, events)
        zone.update(DT, x, y, yaw, v, ev.moved, ev.completion.index, events, 4.9, 2.1)
    crit = time.perf_counter() - t0
    print(f"criteria + work-zone metrics alone: {len(states)} ticks, {1e6 * crit / len(states):.1f} us/tick "
          f"({100 * crit / len(states) / (wall / ticks):.0f}% of a whole tick)")


if __name__ == "__main__":
    main()
