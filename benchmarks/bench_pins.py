"""What the machine pins (wzbench.pins) cost: each pinned component timed with its pin and without, alternately.

- NumPy (``NPY_DISABLE_CPU_FEATURES``): the expert's closed loop (benchmarks/bench_sealing.py's whole tick:
  observation, run_step, World.step, criteria) on two routes;
- torch (``ATEN_CPU_CAPABILITY``, ``ONEDNN_MAX_CPU_ISA``): one BF-Integrated forward pass on a camera frame,
  the torch-backend agent's decision, one thread;
- ONNX Runtime (CPUID without AVX-512 while it is imported, ``WZBENCH_ONNXRUNTIME_ISA``): one forward pass of
  the shipped BF++-Camera graph (the default `make bench` agent's model), one thread.

Each measurement runs in a fresh process (the pins are read at import), ``--rounds`` times, alternating pinned
and unpinned; unpinned sets each variable to the machine's own choice (wzbench keeps what the environment sets).

    .venv/bin/python benchmarks/bench_pins.py [--rounds 3]

Last line: ``numpy_tick_ratio=.. torch_forward_ratio=.. onnxruntime_forward_ratio=..`` (median pinned /
median unpinned).
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
UNPINNED = {"numpy": {"NPY_DISABLE_CPU_FEATURES": ""}, "torch": {"ATEN_CPU_CAPABILITY": "avx512",
                                                                    "ONEDNN_MAX_CPU_ISA": "ALL"},
            "onnxruntime": {"WZBENCH_ONNXRUNTIME_ISA": "native"}}
TORCH_FORWARD = """
import time, statistics, wzbench
wzbench.pins.apply_torch()  # as the runner does, before torch is imported
import torch
from agents.bf.agent import weights_file
from agents.bf.train import load_model
torch.set_num_threads(1)
model, _ = load_model(weights_file("integrated"))
cfg = model.cfg
x = torch.rand(1, 3, cfg.image_height, cfg.image_width)
with torch.no_grad():
    for _ in range(3):
        model(x)
    ts = []
    for _ in range(15):
        t0 = time.perf_counter(); model(x); ts.append(time.perf_counter() - t0)
print(f"{1e3 * statistics.median(ts):.3f} {torch.backends.cpu.get_cpu_capability()}")
"""
ORT_FORWARD = """
import time, statistics, torch
from wzbench import pins
state = pins.apply_onnxruntime()
from agents.bfpp.agent import BFPPCameraAgent
agent = BFPPCameraAgent(backend="onnx")
x = torch.rand(1, 3, agent.cfg.image_height, agent.cfg.image_width).numpy()
for _ in range(10):
    agent.onnx(x)
ts = []
for _ in range(100):
    t0 = time.perf_counter(); agent.onnx(x); ts.append(time.perf_counter() - t0)
print(f"{1e3 * statistics.median(ts):.3f} {'avx2' if state['pinned'] else 'native'}")
"""


def child(code_or_args: list[str], env_over: dict) -> str:
    env = {**os.environ, **env_over}
    out = subprocess.run([sys.executable, *code_or_args], cwd=ROOT, env=env, capture_output=True, text=True,
                         check=True)
    return out.stdout.strip().splitlines()[-1]


def numpy_tick(env_over: dict) -> float:
    line = child([str(ROOT / "benchmarks" / "bench_sealing.py"), "--route-ids", "0,100", "--repeats", "1"], env_over)
    return float(dict(kv.split("=") for kv in line.split())["tick_us"])


def torch_forward(env_over: dict) -> tuple[float, str]:
    ms, isa = child(["-c", TORCH_FORWARD], env_over).split()
    return float(ms), isa


def ort_forward(env_over: dict) -> tuple[float, str]:
    ms, isa = child(["-c", ORT_FORWARD], env_over).split()
    return float(ms), isa


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    res = {k: {"pinned": [], "unpinned": []} for k in ("numpy", "torch", "onnxruntime")}
    isa, ort_isa = {}, {}
    for r in range(args.rounds):
        for mode in ("pinned", "unpinned"):
            res["numpy"][mode].append(numpy_tick({} if mode == "pinned" else UNPINNED["numpy"]))
            ms, isa[mode] = torch_forward({} if mode == "pinned" else UNPINNED["torch"])
            res["torch"][mode].append(ms)
            ms, ort_isa[mode] = ort_forward({} if mode == "pinned" else UNPINNED["onnxruntime"])
            res["onnxruntime"][mode].append(ms)
        print(f"round {r + 1}: numpy tick us pinned {res['numpy']['pinned'][-1]:.1f} unpinned "
              f"{res['numpy']['unpinned'][-1]:.1f}; BF forward ms pinned {res['torch']['pinned'][-1]:.2f} "
              f"({isa['pinned']}) unpinned {res['torch']['unpinned'][-1]:.2f} ({isa['unpinned']}); BF++ ONNX "
              f"forward ms pinned {res['onnxruntime']['pinned'][-1]:.2f} ({ort_isa['pinned']}) unpinned "
              f"{res['onnxruntime']['unpinned'][-1]:.2f} ({ort_isa['unpinned']})", flush=True)
    ratio = {k: statistics.median(v["pinned"]) / statistics.median(v["unpinned"]) for k, v in res.items()}
    print(f"numpy_tick_ratio={ratio['numpy']:.3f} torch_forward_ratio={ratio['torch']:.3f} "
          f"onnxruntime_forward_ratio={ratio['onnxruntime']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
