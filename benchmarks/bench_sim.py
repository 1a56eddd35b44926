"""Simulator speed: wzbench World vs stock highway-env objects on the same scene (one core, no sensors).

Scene: the catalogue layout with the most devices (>= 150; the synthetic closure if no catalogue is built),
five traffic cars on its route / corridor lanes plus the ego. wzbench: ``World.step`` with the ego driven
along its route by a scripted pure-pursuit driver (its cost included). Stock: a highway-env ``Road`` on the
same RoadNetwork (wzbench.sim.road.build_network) with the ego as a highway-env ``Vehicle``, five
``IDMVehicle``s and one ``Obstacle`` per device and prop (sized to its footprint), stepped with
``road.act(); road.step(dt)`` at the same dt.

    .venv/bin/python benchmarks/bench_sim.py [--layout ID_OR_PATH] [--ticks N] [--stock-ticks N]

Last line: ``sim_ticks_per_s=... stock_ticks_per_s=... ratio=...``.
"""
from __future__ import annotations

import argparse
import copy
import glob
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from wzbench.scenarios import model as M  # noqa: E402
from wzbench.scenarios.layout_io import layout_path, load_layout  # noqa: E402
from wzbench.sim import compile  # noqa: E402
from wzbench.sim.driver import RouteFollower  # noqa: E402
from wzbench.sim.road import build_network, build_paths  # noqa: E402
from wzbench.sim.synthetic import closure_layout  # noqa: E402

N_TRAFFIC = 5


def pick_layout(spec: str | None) -> M.Layout:
    if spec:
        p = Path(spec)
        return load_layout(p if p.exists() else layout_path(spec, ROOT / "scenarios" / "layouts", "--layout", spec))
    best = None
    for f in sorted(glob.glob(str(ROOT / "scenarios" / "layouts" / "*.json"))):
        lay = load_layout(f)
        if len(lay.devices) >= 150 and (best is None or len(lay.devices) > len(best.devices)):
            best = lay
    return best or closure_layout(n_traffic=0)


def with_traffic(layout: M.Layout, n: int = N_TRAFFIC) -> M.Layout:
    """Five cars: on the route's option and on the corridor lanes, spread along them."""
    lay = copy.deepcopy(layout)
    names = [f"option:{layout.route.option_id}"] + [f"corridor:{c.corridor_id}" for c in layout.corridor]
    paths = build_paths(lay)
    specs = []
    for k in range(n):
        name = names[k % len(names)]
        length = paths[name].length
        s0 = min(40.0 + 35.0 * k, 0.6 * length)
        specs.append(M.TrafficSpec("lead" if name.startswith("option") else "adjacent", name, s0,
                                   0.8 * layout.work_zone.speed_limit + 0.5 * k))
    lay.traffic = specs
    return lay


def bench_wzbench(layout: M.Layout, ticks: int) -> tuple[float, str]:
    """Episodes along the route (seeds 0, 1, ...) until `ticks` ticks were timed; compile time not timed."""
    speed = min(layout.work_zone.speed_limit, 15.0)
    world = compile(layout, seed=0)
    drv = RouteFollower(layout.route.waypoints, target_speed=speed)
    for _ in range(20):  # warm-up
        world.step(drv(world))
    done = episodes = 0
    elapsed = 0.0
    while done < ticks:
        world = compile(layout, seed=episodes)
        drv = RouteFollower(layout.route.waypoints, target_speed=speed)
        episodes += 1
        n = 0
        t0 = time.perf_counter()
        while done + n < ticks and drv._i < len(drv.pts) - 3:
            world.step(drv(world))
            n += 1
        elapsed += time.perf_counter() - t0
        done += n
    return done / elapsed, f"{episodes} episode(s) along the {drv.s[-1]:.0f} m route"


def bench_stock(layout: M.Layout, ticks: int, max_seconds: float = 20.0) -> tuple[float, int]:
    from highway_env.road.road import Road
    from highway_env.vehicle.behavior import IDMVehicle
    from highway_env.vehicle.kinematics import Vehicle
    from highway_env.vehicle.objects import Obstacle

    net, _ = build_network(layout)
    road = Road(network=net, np_random=np.random.default_rng(0), record_history=False)
    sx, sy, syaw = layout.route.start
    ego = Vehicle(road, [sx, sy], math.radians(syaw), speed=10.0)
    road.vehicles.append(ego)
    paths = build_paths(layout)
    for spec in layout.traffic:
        x, y, h = paths[spec.path].pose(spec.s0)
        v = IDMVehicle(road, [x, y], h, speed=spec.speed, target_speed=spec.speed)
        road.vehicles.append(v)
    for d in list(layout.devices) + list(layout.props):
        ob = Obstacle(road, [d.x, d.y], math.radians(d.yaw_deg))
        ob.LENGTH, ob.WIDTH = d.length, d.width
        ob.diagonal = math.hypot(d.length, d.width)
        road.objects.append(ob)
    dt = 0.05
    for _ in range(2):
        road.act()
        road.step(dt)
    n = 0
    t0 = time.perf_counter()
    while n < ticks and (n < 3 or time.perf_counter() - t0 < max_seconds):
        ego.act({"acceleration": 0.0, "steering": 0.0})
        road.act()
        road.step(dt)
        n += 1
    return n / (time.perf_counter() - t0), n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layout", default=None, help="layout id or path (default: the catalogue layout with most devices)")
    ap.add_argument("--ticks", type=int, default=4000)
    ap.add_argument("--stock-ticks", type=int, default=400)
    ap.add_argument("--stock-seconds", type=float, default=20.0, help="time budget per stock measurement")
    a = ap.parse_args(argv)
    scenes = [("synthetic straight-lane closure", with_traffic(closure_layout(n_traffic=0)))]
    scenes.append(("catalogue", with_traffic(pick_layout(a.layout))))
    for label, layout in scenes:
        kinds = sorted({ln.geometry.get("kind") for ln in layout.road.lanes})
        print(f"[{label}] layout {layout.layout_id}: {len(layout.devices)} devices, {len(layout.props)} props, "
              f"{len(layout.traffic)} traffic cars + ego, lanes {'/'.join(kinds)}, dt 0.05 s")
        sim, note = bench_wzbench(layout, a.ticks)
        print(f"  wzbench World.step: {sim:.0f} ticks/s over {a.ticks} ticks ({note})")
        stock, n = bench_stock(layout, a.stock_ticks, a.stock_seconds)
        print(f"  stock highway-env Road (IDMVehicle + one Obstacle per device/prop): {stock:.1f} ticks/s over {n} ticks")
        print(f"  ratio {sim / stock:.1f}")
    print(f"sim_ticks_per_s={sim:.0f} stock_ticks_per_s={stock:.1f} ratio={sim / stock:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
