"""Per-decision cost of each agent, measured in one run under the same load: the leaderboard's latency column.

Runs every agent in this process (one thread, no pool) over the same routes (default 0,1,2: one layout under
the three weathers) and reports, weighted by decisions: mean ms per decision spent rendering the agent's
sensors and in its run_step, and the model's parameter count. `leaderboard_3cam` is a Leaderboard 2.0 agent
(benchmarks/lb_three_cam_agent.py: three 800x600 cameras, LiDAR, radar) through the adapter. Wall-clock numbers: medians of routes are noisy
on shared cores (about +-20 %); compare agents within one run only.

    python benchmarks/agent_latency.py [--agents expert,map_follower,rules,tfpp_style,bfpp_cam,bfpp_lidar,
                                                 leaderboard_3cam]
                                       [--routes 0,1,2] [--out results/reference/agent_latency.json]

Last line: `<agent>_sensor_ms=.. <agent>_agent_ms=..` for every agent.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(k, "1")

AGENTS = "expert,map_follower,rules,tfpp_style,bfpp_cam,bfpp_lidar,leaderboard_3cam"
# names for agents given as files: a Leaderboard 2.0 agent with three 800x600 cameras, LiDAR and radar
FILES = {"leaderboard_3cam": str(ROOT / "benchmarks" / "lb_three_cam_agent.py")}


def describe(agent_name: str) -> tuple[int, str | None]:
    """(parameters of the agent's learned model, 0 for rule-based and privileged agents; its inference backend)."""
    from wzbench.api.registry import resolve_agent

    agent = resolve_agent(FILES.get(agent_name, agent_name)).load_class()()
    model = getattr(agent, "model", None)
    params = int(sum(p.numel() for p in model.parameters())) if model is not None else 0
    return params, getattr(agent, "backend", None)


def measure(agent_name: str, routes: str) -> dict:
    import torch

    from wzbench.runner.run import RunOptions, run_benchmark

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        run_benchmark(RunOptions(agent=FILES.get(agent_name, agent_name), route_ids=routes, out=tmp, workers=0,
                                 progress=False))
        recs = json.loads((Path(tmp) / "results.json").read_text())["_checkpoint"]["records"]
    n = sum(r["timing"]["decisions"] for r in recs)
    sensor = sum(r["timing"]["sensor_ms"] * r["timing"]["decisions"] for r in recs) / max(n, 1)
    agent = sum(r["timing"]["agent_ms"] * r["timing"]["decisions"] for r in recs) / max(n, 1)
    params, backend = describe(agent_name)
    return {"agent": agent_name, "routes": routes, "decisions": n, "sensor_ms": round(sensor, 2),
            "agent_ms": round(agent, 2), "step_ms": round(sensor + agent, 2), "parameters": params,
            "backend": backend, "wall_s": round(sum(r["meta"]["duration_system"] for r in recs), 2)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", default=AGENTS)
    ap.add_argument("--routes", default="0,1,2")
    ap.add_argument("--out", default=None, help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    rows = []
    for name in args.agents.split(","):
        row = measure(name.strip(), args.routes)
        rows.append(row)
        print(f"{row['agent']:<14} decisions {row['decisions']:5d}  sensors {row['sensor_ms']:7.2f} ms  "
              f"run_step {row['agent_ms']:7.2f} ms  params {row['parameters']:>10,}  backend {row['backend']}",
              flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")
    print(" ".join(f"{r['agent']}_sensor_ms={r['sensor_ms']} {r['agent']}_agent_ms={r['agent_ms']}" for r in rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
