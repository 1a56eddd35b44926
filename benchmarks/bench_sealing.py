"""Cost of sealing what agents receive (wzbench.privileged, runner.observe.sealed) against the cost of a tick.

Drives the expert (MAP track, a decision every tick: the agent that pays the most for sealing) through
catalogue routes in process, as the runner's loop does, and measures per tick: the whole tick (observation with
its ground-truth snapshot, the expert's run_step, ``World.step``, the criteria, the work-zone metrics and the
trajectory hash, as in runner.episode), the world part alone (``World.step`` + criteria), and what sealing costs: one ground-truth snapshot (frozen ego / traffic views; the
device and prop tables are copied again only on ticks where an object moved) plus the read-only marking of every
sensor output. A sensor agent pays only the read-only flags on its fresh arrays.

    .venv/bin/python benchmarks/bench_sealing.py [--route-ids 0,40,100,160] [--repeats 5]

Last line: ``tick_us=.. world_us=.. seal_us=.. seal_pct_of_tick=..`` (medians over all ticks).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.expert import ExpertAgent  # noqa: E402
from wzbench import sim  # noqa: E402
from wzbench.api.route_plan import make_route_plan  # noqa: E402
from wzbench.api.sensors import validate_sensors  # noqa: E402
from wzbench.clock import DT  # noqa: E402
from wzbench.runner import criteria as C  # noqa: E402
from wzbench.runner.episode import TrajectoryHash  # noqa: E402
from wzbench.runner.observe import Observer, sealed  # noqa: E402
from wzbench.runner.route import LaneIndex, RouteGeometry  # noqa: E402
from wzbench.runner.workzone import WorkZoneMetrics  # noqa: E402
from wzbench.scenarios.layout_io import layout_path, layouts_dir_of, load_layout  # noqa: E402
from wzbench.scenarios.routes_xml import load_routes  # noqa: E402

ROUTES = ROOT / "scenarios" / "workzoneplan228.xml"


def measure_route(entry, repeats: int) -> tuple[list[float], list[float], list[float]]:
    """(whole tick, world + criteria, sealing) seconds for every tick of one expert drive."""
    layout = load_layout(layout_path(entry.layout_id, layouts_dir_of(ROUTES)))
    world = sim.compile(layout, 0, weather=entry.weather_id)
    route = RouteGeometry.from_layout(layout)
    evaluator = C.Evaluator(route, LaneIndex.from_layout(layout), C.DEFAULT_TICK_CAP)
    zone = WorkZoneMetrics(layout, route, world.devices, lambda: world.devices)
    hasher = TrajectoryHash()
    agent = ExpertAgent()
    specs = validate_sensors(agent.sensors(), agent.track)  # ground truth + speedometer
    observer = Observer(specs, world, layout, entry.weather_id, 0)
    agent.setup(make_route_plan(layout.route.waypoints, layout.route.commands, map_lanes=layout.road.lanes), {})
    ticks, worlds, seals = [], [], []
    tick = 0
    while True:
        t0 = time.perf_counter()
        obs = observer.observe(tick, tick * DT)
        control = agent.run_step(obs, tick * DT)
        t1 = time.perf_counter()
        events = world.step(control)
        tick += 1
        e = world.ego
        done = evaluator.step(tick, tick * DT, e.x, e.y, e.yaw, e.speed, events)
        t2 = time.perf_counter()
        hasher.update(tick, e, control)
        zone.update(DT, e.x, e.y, e.yaw, e.speed, evaluator.moved, evaluator.completion.index, events, e.length,
                    e.width)
        t3 = time.perf_counter()
        values = [data for _, data in obs.values()]
        t4 = time.perf_counter()
        for _ in range(repeats):  # the sealing alone: one snapshot + every sensor output marked read-only
            observer.ground_truth.snapshot()
            for v in values:
                sealed(v)
        t5 = time.perf_counter()
        ticks.append(t3 - t0)
        worlds.append(t2 - t1)
        seals.append((t5 - t4) / repeats)
        if done:
            return ticks, worlds, seals


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--route-ids", default="0,40,100,160")
    ap.add_argument("--repeats", type=int, default=5, help="snapshots per tick (their mean is one sample)")
    args = ap.parse_args(argv)
    all_ticks, all_worlds, all_seals = [], [], []
    for entry in load_routes(ROUTES, args.route_ids):
        ticks, worlds, seals = measure_route(entry, args.repeats)
        all_ticks += ticks
        all_worlds += worlds
        all_seals += seals
        print(f"route {entry.route_id:>3} {entry.layout_id:<34} ticks {len(ticks):>5}  tick "
              f"{1e6 * statistics.median(ticks):7.1f} us  world {1e6 * statistics.median(worlds):7.1f} us  "
              f"seal {1e6 * statistics.median(seals):6.1f} us")
    tick_us, world_us, seal_us = (1e6 * statistics.median(v) for v in (all_ticks, all_worlds, all_seals))
    print(f"tick_us={tick_us:.1f} world_us={world_us:.1f} seal_us={seal_us:.1f} "
          f"seal_pct_of_tick={100 * seal_us / tick_us:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
