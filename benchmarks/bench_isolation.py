"""What running the agent apart from the judge costs (wzbench.agenthost; docs/running.md, Isolation).

Decision cost: drives the same routes with ``--isolation none`` and with an isolated agent (``sandbox`` by
default), in this process, alternating the two `--repeats` times, and reads each route's mean ms per decision
(sensors rendered by the judge + the agent's run_step, which isolated includes sending the sensors across and the
control back). One core by default (`--cpus`), as each route has in a run with one worker per core; unpinned,
the judge and its agent wake each other on different cores, which costs more on a virtual machine. Prints
medians and their ratio.

    .venv/bin/python benchmarks/bench_isolation.py --agent bfpp_cam [--route-ids 0,40] [--tick-cap 600] [--cpus all]
    .venv/bin/python benchmarks/bench_isolation.py --agent benchmarks/lb_three_cam_agent.py

Last line: ``decision_ms_inprocess=.. decision_ms_isolated=.. overhead_pct=..``.

Wall time: ``--wall`` runs ``wzbench run`` over the routes (all 228 by default) with ``--workers 2`` twice, in
process and isolated, and prints ``wall_s_inprocess=.. wall_s_isolated=.. ratio=..`` (one sitting; the machine's
load moves both). Nothing here is a test: timings are noisy on shared cores.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from wzbench.agenthost.sandbox import default_isolation, end_zygotes  # noqa: E402
from wzbench.runner.run import RunOptions, run_benchmark  # noqa: E402


def decision_ms(agent: str, route_ids: str, tick_cap: int, isolation: str, out: Path) -> list[float]:
    """Mean ms per decision (sensors + agent) of each route of one run."""
    import contextlib
    import io
    import json

    with contextlib.redirect_stdout(io.StringIO()):  # the run's own table
        run_benchmark(RunOptions(agent=agent, route_ids=route_ids, tick_cap=tick_cap, workers=0, isolation=isolation,
                                 out=str(out), progress=False))
    records = json.loads((out / "results.json").read_text())["_checkpoint"]["records"]
    return [r["timing"]["sensor_ms"] + r["timing"]["agent_ms"] for r in records if r.get("timing")]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agent", default="bfpp_cam")
    p.add_argument("--route-ids", default="0,40")
    p.add_argument("--tick-cap", type=int, default=600)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--isolation", default=default_isolation(), choices=("sandbox", "process"))
    p.add_argument("--cpus", default="0", help="CPUs this process and the agents' run on (default 0: one core, as "
                   "each route has in a run with as many workers as cores; 'all': unpinned, where an isolated "
                   "agent and its judge wake each other on different cores)")
    p.add_argument("--wall", action="store_true", help="time whole runs with 2 workers instead")
    p.add_argument("--wall-routes", default=None, help="route ids for --wall (default: all 228)")
    a = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_isolation_"))
    if a.cpus != "all" and not a.wall:
        os.sched_setaffinity(0, {int(c) for c in a.cpus.split(",")})  # inherited by the agents' processes
    for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        os.environ.setdefault(k, "1")  # as pool workers run
    if a.wall:
        walls = {}
        for iso in ("none", a.isolation):
            import contextlib
            import io

            t0 = time.perf_counter()
            with contextlib.redirect_stdout(io.StringIO()):
                run_benchmark(RunOptions(agent=a.agent, route_ids=a.wall_routes, workers=2, isolation=iso,
                                         out=str(tmp / f"wall_{iso}"), progress=False))
            walls[iso] = time.perf_counter() - t0
        print(f"agent={a.agent} isolation={a.isolation} wall_s_inprocess={walls['none']:.1f} "
              f"wall_s_isolated={walls[a.isolation]:.1f} ratio={walls[a.isolation] / walls['none']:.3f}")
        return 0
    got: dict[str, list[float]] = {"none": [], a.isolation: []}
    for k in range(a.repeats):
        for iso in ("none", a.isolation):
            got[iso] += decision_ms(a.agent, a.route_ids, a.tick_cap, iso, tmp / f"{iso}_{k}")
    end_zygotes()
    here, apart = statistics.median(got["none"]), statistics.median(got[a.isolation])
    print(f"agent={a.agent} routes={a.route_ids} tick_cap={a.tick_cap} repeats={a.repeats} "
          f"isolation={a.isolation} cpus={a.cpus} samples={len(got['none'])}")
    print(f"decision_ms_inprocess={here:.2f} decision_ms_isolated={apart:.2f} "
          f"overhead_pct={100.0 * (apart - here) / here:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
