"""Run Bench2Drive's own tools, unchanged, on a wzbench run folder and compare them with wzbench's summary.

    .venv/bin/python benchmarks/check_bench2drive_tools.py RUN_DIR --bench2drive PATH/TO/Bench2Drive

Runs ``tools/merge_route_json.py -f RUN_DIR`` and ``tools/efficiency_smoothness_benchmark.py -f
RUN_DIR/merged.json -m RUN_DIR`` from a Bench2Drive checkout (not shipped here), prints their output and exits 1
unless their Driving Efficiency and Smoothness equal the run's wzbench/summary.json (relative 1e-9).
"""
from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from wzbench.runner.results import summary_path  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--bench2drive", type=Path, required=True, help="a Bench2Drive checkout (its tools/ folder)")
    args = ap.parse_args(argv)
    tools = args.bench2drive / "tools"
    for name in ("merge_route_json.py", "efficiency_smoothness_benchmark.py"):
        if not (tools / name).is_file():
            print(f"check_bench2drive_tools: {tools / name} not found", file=sys.stderr)
            return 2
    merged = subprocess.run([sys.executable, str(tools / "merge_route_json.py"), "-f", str(args.run_dir)],
                            capture_output=True, text=True)
    print(merged.stdout + merged.stderr)
    res = subprocess.run([sys.executable, str(tools / "efficiency_smoothness_benchmark.py"), "-f",
                          str(args.run_dir / "merged.json"), "-m", str(args.run_dir)], capture_output=True, text=True)
    print(res.stdout + res.stderr)
    if merged.returncode or res.returncode:
        return 1
    s = json.loads(summary_path(args.run_dir).read_text())
    eff = float(re.search(r"Driving Efficiency=(\S+)", res.stdout).group(1))
    smooth = float(re.search(r"Driving Smoothness=(\S+)", res.stdout).group(1))
    ok = (math.isclose(eff, s["driving_efficiency"], rel_tol=1e-9)
          and math.isclose(smooth, s["driving_smoothness"], rel_tol=1e-9))
    print(f"bench2drive efficiency={eff} smoothness={smooth}; wzbench efficiency={s['driving_efficiency']} "
          f"smoothness={s['driving_smoothness']}; {'agree' if ok else 'DIFFER'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
