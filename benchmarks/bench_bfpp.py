"""BF++ speed, one intra-op thread.

1. Per decision on real route frames (the closed-loop cost a user pays): the shipped BF++-Camera drives the given
   routes once (in this process, its sensors timed by the runner); every observation it received is kept, then
   replayed through the agent on each inference path, the paths taking turns frame by frame (same frames, same
   load). A decision = sensors (the runner's mean ms per decision on those routes; the same for every path) +
   run_step (preprocessing, model, decoding, controller). Medians over decisions.
2. Model only, with `--models`: parameters and ms per frame of eager torch (tiny and full configs) and ONNX
   Runtime fp32 / int8 (tiny), on random inputs (median of --repeats runs).

    .venv/bin/python benchmarks/bench_bfpp.py [--routes 0,100] [--before onnx] [--after onnx_int8]
                                              [--agent bfpp_cam] [--models] [--repeats 5]

Last line: `decision_ms_before=.. decision_ms_after=.. speedup=..` (before = --before, today's default fp32 ONNX
Runtime path; after = --after).
"""
from __future__ import annotations

import argparse
import json
import os
import pickle
import statistics
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
for _k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_k, "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from agents.bfpp.agent import BFPPCameraAgent, BFPPCameraLidarAgent  # noqa: E402
from agents.bfpp.model import BFPP, lidar_parameter_count, make_config, parameter_count  # noqa: E402

AGENTS = {"bfpp_cam": BFPPCameraAgent, "bfpp_lidar": BFPPCameraLidarAgent}
CAPTURE_ENV = "BENCH_BFPP_CAPTURE"  # where the recording agent leaves its observations


def _copied(value):
    """A copy of an observation that pickles: arrays copied (read-only again on replay), mappings as dicts."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, Mapping):
        return {k: _copied(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return tuple(_copied(v) for v in value)
    return value


def _sealed(value):
    """The replayed observation in the harness's types: read-only arrays, read-only mappings."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
        return value
    if isinstance(value, dict):
        return MappingProxyType({k: _sealed(v) for k, v in value.items()})
    if isinstance(value, tuple):
        return tuple(_sealed(v) for v in value)
    return value


class _Recorder:
    """Drives like the wrapped agent (default backend) and pickles every observation it receives on destroy."""

    agent_class = BFPPCameraAgent

    def __init__(self):
        self.inner = self.agent_class(backend="onnx")
        self.track, self.decision_hz = self.inner.track, self.inner.decision_hz
        self.frames: list = []

    def sensors(self):
        return self.inner.sensors()

    def setup(self, plan, config=None):
        self.plan = plan
        self.inner.setup(plan, config)

    def run_step(self, obs, timestamp):
        self.frames.append((_copied(obs), timestamp))  # the harness may reuse its buffers
        return self.inner.run_step(obs, timestamp)

    def destroy(self):
        path = Path(os.environ[CAPTURE_ENV]) / f"{time.monotonic_ns()}.pkl"
        path.write_bytes(pickle.dumps((self.plan, self.frames)))
        self.inner.destroy()


class RecordCamera(_Recorder):
    agent_class = BFPPCameraAgent


class RecordCameraLidar(_Recorder):
    agent_class = BFPPCameraLidarAgent


def capture(agent: str, routes: str, tmp: Path) -> tuple[list, float]:
    """Drive `routes` with the recording agent: ([(plan, [(obs, t), ...]) per route], sensor ms per decision)."""
    from wzbench.runner.run import RunOptions, run_benchmark

    os.environ[CAPTURE_ENV] = str(tmp)
    recorder = "RecordCamera" if agent == "bfpp_cam" else "RecordCameraLidar"
    run_benchmark(RunOptions(agent=f"{Path(__file__).resolve()}:{recorder}", route_ids=routes, out=str(tmp / "run"),
                             workers=0, progress=False))
    recs = json.loads((tmp / "run" / "results.json").read_text())["_checkpoint"]["records"]
    bad = [f"{r['route_id']}: {r['status']} {r.get('fault', '')}" for r in recs if "crashed" in r["status"]]
    if bad:
        raise SystemExit("bench_bfpp: the capture run failed: " + "; ".join(bad))
    n = sum(r["timing"]["decisions"] for r in recs)
    sensor_ms = sum(r["timing"]["sensor_ms"] * r["timing"]["decisions"] for r in recs) / max(n, 1)
    runs = [pickle.loads(p.read_bytes()) for p in sorted(tmp.glob("*.pkl"))]
    return runs, sensor_ms


def decision_ms(agent: str, routes: str, before: str, after: str) -> tuple[float, float, float, int]:
    """(sensor ms, median run_step ms before, after, decisions) on the frames of `routes`."""
    with tempfile.TemporaryDirectory() as tmp:
        runs, sensor_ms = capture(agent, routes, Path(tmp))
    cls = AGENTS[agent]
    paths = {name: cls(backend=name) for name in (before, after)}
    times: dict[str, list[float]] = {name: [] for name in paths}
    for plan, frames in runs:
        for a in paths.values():
            a.setup(plan, {})
        for obs, t in frames:
            obs = _sealed(obs)
            for name, a in paths.items():
                t0 = time.perf_counter()
                a.run_step(obs, t)
                times[name].append((time.perf_counter() - t0) * 1000)
    n = len(times[before])
    return sensor_ms, statistics.median(times[before]), statistics.median(times[after]), n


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


def model_latencies(repeats: int) -> None:
    res = {}
    for name, lidar, key in (("tiny", False, "tiny_192x108"), ("tiny", True, "tiny_lidar_192x108"),
                             ("full", False, "full_768x432"), ("full", True, "full_lidar_768x432")):
        m = BFPP(make_config(name, use_lidar=lidar)).eval()
        ms = latency_ms(m, repeats)
        res[key] = ms
        onnx = ""
        if name == "tiny":
            res[key + "_onnx"] = onnx_latency_ms(m, repeats)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent", default="bfpp_cam", choices=sorted(AGENTS))
    ap.add_argument("--routes", default="0,100", help="route ids whose frames are replayed (default 0,100)")
    ap.add_argument("--before", default="onnx", help="inference path measured first (default onnx: fp32)")
    ap.add_argument("--after", default="onnx_int8", help="inference path compared with it (default onnx_int8)")
    ap.add_argument("--models", action="store_true", help="also time the models alone on random inputs")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.models:
        model_latencies(args.repeats)
    sensor, before, after, n = decision_ms(args.agent, args.routes, args.before, args.after)
    print(f"{args.agent} routes {args.routes}: {n} decisions, sensors {sensor:.2f} ms per decision (runner), "
          f"run_step median {args.before} {before:.2f} ms, {args.after} {after:.2f} ms")
    b, a = sensor + before, sensor + after
    print(f"decision_ms_before={b:.2f} decision_ms_after={a:.2f} speedup={b / a:.2f}")


if __name__ == "__main__":
    main()
