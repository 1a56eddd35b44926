"""BF++ parameters and per-frame latency (median of N runs, one intra-op thread, fp32): eager torch, and
ONNX Runtime for the tiny configs (the agents' default backend, agents/onnx_backend.py).

    .venv/bin/python benchmarks/bench_bfpp.py [--repeats 5]

Last line: `tiny_192x108_ms=.. tiny_lidar_192x108_ms=.. full_768x432_ms=.. full_params=.. tiny_params=..
tiny_192x108_onnx_ms=.. tiny_lidar_192x108_onnx_ms=..`
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch

from agents.bfpp.model import BFPP, lidar_parameter_count, make_config, parameter_count


def latency_ms(model: BFPP, repeats: int) -> float:
    cfg = model.cfg
    x = torch.randn(1, 3, cfg.image_height, cfg.image_width)
    r = torch.rand(1, 3, cfg.image_height, cfg.image_width) if cfg.use_lidar else None
    times = []
    with torch.no_grad():
        model(x, r)
        for _ in range(repeats):
            t = time.perf_counter()
            model(x, r)
            times.append((time.perf_counter() - t) * 1000)
    return statistics.median(times)


def onnx_latency_ms(model: BFPP, repeats: int) -> float:
    """The same forward exported to ONNX and run on ONNX Runtime with one thread."""
    from agents.bfpp.decode import DECODED_OUTPUTS as OUTPUTS
    from agents.onnx_backend import OnnxModel, OutputTuple, export

    cfg = model.cfg
    x = torch.randn(1, 3, cfg.image_height, cfg.image_width)
    inputs = (x,) + ((torch.rand(1, 3, cfg.image_height, cfg.image_width),) if cfg.use_lidar else ())
    names = ("image", "lidar")[:len(inputs)]
    with tempfile.TemporaryDirectory() as tmp:
        path = export(OutputTuple(model, OUTPUTS), inputs, names, OUTPUTS, Path(tmp) / "m.onnx")
        run = OnnxModel(path, names)
        arrays = [t.numpy() for t in inputs]
        run(*arrays)
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            run(*arrays)
            times.append((time.perf_counter() - t) * 1000)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    res = {}
    for name, lidar, key in (("tiny", False, "tiny_192x108"), ("tiny", True, "tiny_lidar_192x108"),
                             ("full", False, "full_768x432"), ("full", True, "full_lidar_768x432")):
        m = BFPP(make_config(name, use_lidar=lidar)).eval()
        ms = latency_ms(m, args.repeats)
        res[key] = ms
        onnx = ""
        if name == "tiny":
            res[key + "_onnx"] = onnx_latency_ms(m, args.repeats)
            onnx = f", ONNX Runtime {res[key + '_onnx']:7.1f} ms/frame"
        print(f"{name:5s} lidar={lidar!s:5s} params={parameter_count(m) / 1e6:6.2f}M "
              f"(LiDAR branch {lidar_parameter_count(m) / 1e6:.2f}M) {m.cfg.image_width}x{m.cfg.image_height}: "
              f"{ms:7.1f} ms/frame{onnx}")
    full = parameter_count(BFPP(make_config("full")))
    tiny = parameter_count(BFPP(make_config("tiny")))
    print(f"tiny_192x108_ms={res['tiny_192x108']:.1f} tiny_lidar_192x108_ms={res['tiny_lidar_192x108']:.1f} "
          f"full_768x432_ms={res['full_768x432']:.1f} full_params={full} tiny_params={tiny} "
          f"tiny_192x108_onnx_ms={res['tiny_192x108_onnx']:.1f} "
          f"tiny_lidar_192x108_onnx_ms={res['tiny_lidar_192x108_onnx']:.1f}")


if __name__ == "__main__":
    main()
