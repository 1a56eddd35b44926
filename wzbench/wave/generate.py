"""`wzbench wave generate`: the frame plan, parallel workers, resumable writing, splits and manifest.

Plan (deterministic for --seed): per town, `layouts_per_town` NEW layouts (never the closed-loop ones: seeds
``(TRAIN_SEED_BASE + seed) * 100000 + town * 1000 + k * 10 + attempt``, far from the catalogue's
``2026 * 100000 + ...``), families in the proportions of the town's catalogue mix, the main device type cycling
through the requested types. Each trajectory option of a layout is replayed `replays` times, each replay under
one condition (cycling through the requested conditions, offset per layout so every condition meets every
family and device type) with its own seeded perturbations (wzbench.wave.replay). A sequence renders one
layout / option / condition; its frames are named ``<town>_<family>_<k>_<option>_r<replay>_<frame>``.

Splits: town01 / town10 layouts with k % 10 == 9 are validation, the other town01 / town10 layouts training,
town02-05 out-of-distribution (``ood``); written to splits.json and into each frame's metadata.

Output (DATA/): images/<name>.png (RGB), annotations/<name>.json (paper's schema + extensions), lidar/<name>.npz
(points float32 (N, 4) x y z intensity in the LiDAR frame, tags uint8), raster/<name>.png (LiDAR raster: depth
clip(d,0,60)/60, height clip((h+1)/4,0,1), hit mask as 8-bit RGB), manifest.json, splits.json. The annotation
JSON is written last (atomically), so a frame is finished exactly when its annotation exists; a rerun skips
finished frames. --limit N gives each sequence a quota by a round-robin over the sequences and spreads it
evenly along the sequence, so a small sample spans all layouts, conditions, device types and zone parts.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from wzbench.errors import InputError
from wzbench.scenarios import model as M
from wzbench.sim.tyres import DEFAULT_WEATHER_MODEL
from wzbench.wave import schema

TRAIN_SEED_BASE = 7000
ID_TOWNS = ("town01", "town10")
OOD_TOWNS = ("town02", "town03", "town04", "town05")
VAL_EVERY = 10
MAX_ATTEMPTS = 30
SPLITS = ("train", "val", "ood")
WORKER_RESTARTS = 3  # fresh pools after a worker process dies


@dataclass(frozen=True)
class Sequence:
    town: str
    k: int
    family: str
    device_type: str
    layout_seed: int
    option_id: str
    command: str
    replay: int
    condition: str
    seed: int
    split: str
    n_frames: int
    kind: str = "r"  # "r": seeded replay of the option (wzbench.wave.replay); "a": an agent's own rollout

    @property
    def layout_key(self) -> str:
        return f"{self.town}_{self.family}_{self.k:03d}"

    @property
    def key(self) -> str:
        return f"{self.layout_key}_{self.option_id}_{self.kind}{self.replay}"

    def frame_name(self, i: int) -> str:
        return f"{self.key}_{i:04d}"


@dataclass(frozen=True)
class GenConfig:
    towns: tuple[str, ...] = ID_TOWNS
    conditions: tuple[str, ...] = schema.CONDITIONS
    devices: tuple[str, ...] = M.CHANNELISING_TYPES
    layouts_per_town: int = 24
    replays: int = 3
    seed: int = 0
    width: int = 192
    height: int = 108
    frame_dt: float = 0.4
    sensors: bool = True  # camera + LiDAR through wzbench.sensors; False = annotations only (analytic occlusion)
    splits: tuple[str, ...] = SPLITS  # only these splits' layouts are planned (their frames are the same as in a
    # run of every split: sequences are seeded by town, layout, option and replay)
    weather_model: str = DEFAULT_WEATHER_MODEL  # the sensors' (and DAgger rollouts' road) weather model, as a run's


def split_of(town: str, k: int) -> str:
    if town in ID_TOWNS:
        return "val" if k % VAL_EVERY == VAL_EVERY - 1 else "train"
    return "ood"


def town_families(town: str) -> list[str]:
    from wzbench.scenarios.catalogue import TOWN_FAMILIES

    fams: list[str] = []
    for fam, n in TOWN_FAMILIES[town]:
        fams += [fam] * n
    # interleave so that the first layouts of a town already cover its families
    order = sorted(range(len(fams)), key=lambda i: (fams[:i].count(fams[i]) / fams.count(fams[i]), i))
    return [fams[i] for i in order]


def training_layout(town: str, k: int, devices: tuple[str, ...], seed: int) -> M.Layout:
    """Layout k of a town for the dataset (deterministic; never a closed-loop catalogue layout)."""
    from wzbench.scenarios.recipes import build_layout

    fams = town_families(town)
    family = fams[k % len(fams)]
    device = devices[(k + M.TOWNS.index(town)) % len(devices)]
    base = (TRAIN_SEED_BASE + seed) * 100_000 + M.TOWNS.index(town) * 1000 + k * 10
    last = None
    for attempt in range(MAX_ATTEMPTS):
        try:
            return build_layout(town, family, base + attempt, layout_id=f"{town}_{family}_{k:03d}", index=k,
                                device_type=device)
        except InputError as exc:
            last = exc
    raise RuntimeError(f"no valid draw for {town} {family} k={k} ({last})")


def _seq_seed(cfg: GenConfig, town: str, k: int, option_index: int, replay: int) -> int:
    return int(np.random.SeedSequence([cfg.seed, M.TOWNS.index(town), k, option_index, replay]).generate_state(1)[0])


def build_plan(cfg: GenConfig, progress: bool = False) -> list[Sequence]:
    from wzbench.wave.replay import replay_poses

    seqs: list[Sequence] = []
    jobs = [(t, k) for k in range(cfg.layouts_per_town) for t in cfg.towns if split_of(t, k) in cfg.splits]
    it = jobs
    if progress:
        from tqdm import tqdm

        it = tqdm(jobs, desc="plan (layouts)", unit="layout", leave=False)
    for town, k in it:
        lay = training_layout(town, k, cfg.devices, cfg.seed)
        for oi, opt in enumerate(lay.trajectory_options):
            for r in range(cfg.replays):
                cond = cfg.conditions[(k * 4 + r * 5 + oi * 2 + M.TOWNS.index(town)) % len(cfg.conditions)]
                seed = _seq_seed(cfg, town, k, oi, r)
                n = len(replay_poses(opt.points, np.random.default_rng(seed), lay.work_zone.approach_speed,
                                     cfg.frame_dt))
                seqs.append(Sequence(town, k, lay.family, lay.device_type, lay.seed, opt.option_id, opt.command, r,
                                     cond, seed, split_of(town, k), n))
    return seqs


def select_frames(plan: list[Sequence], limit: int | None) -> dict[int, list[int]]:
    """Sequence index -> frame indices to produce (all, or the first `limit` of a round-robin)."""
    if limit is None:
        return {i: list(range(s.n_frames)) for i, s in enumerate(plan)}
    out: dict[int, list[int]] = {}
    taken, depth = 0, 0
    longest = max((s.n_frames for s in plan), default=0)
    while taken < limit and depth < longest:
        for i, s in enumerate(plan):
            if depth < s.n_frames:
                out.setdefault(i, []).append(depth)
                taken += 1
                if taken >= limit:
                    break
        depth += 1
    # spread each sequence's quota evenly along it (start, work zone, split, end), not only its first frames
    for i, idx in out.items():
        n, q = plan[i].n_frames, len(idx)
        out[i] = sorted({int(round(v)) for v in np.linspace(0, n - 1, q)}) if q > 1 else [n // 2]
    return out


# ---------------------------------------------------------------- writing

def _atomic_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)


def _png_bytes(img: np.ndarray) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(img)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def _npz_bytes(**arrays) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


class SequenceWorker:
    """Renders and annotates the frames of sequences; keeps the last layout and sensor rig between calls."""

    source = ""  # metadata.source of the frames ("" = the seeded replays, written without the key)

    def __init__(self, cfg: GenConfig, out: Path):
        from wzbench.pinhole import PinholeCamera

        self.cfg = cfg
        self.out = out
        self.camera = PinholeCamera(cfg.width, cfg.height)
        self._layout_key = None
        self._layout = None
        self._scene = None
        self._rig = None
        self._rig_key = None

    def _load(self, seq: Sequence):
        from wzbench.wave.annotate import SceneGeometry

        if self._layout_key != seq.layout_key:
            self._layout = training_layout(seq.town, seq.k, self.cfg.devices, self.cfg.seed)
            self._scene = SceneGeometry.from_layout(self._layout)
            self._layout_key = seq.layout_key
        if self.cfg.sensors and self._rig_key != (seq.layout_key, seq.condition):
            from wzbench.wave.capture import SensorRig

            if self._rig is not None:
                self._rig.close()
            self._rig = SensorRig(self._layout, schema.condition_weather(seq.condition), self.cfg.width,
                                  self.cfg.height, seed=seq.seed, model=self.cfg.weather_model)
            self._rig_key = (seq.layout_key, seq.condition)

    def poses(self, seq: Sequence) -> list:
        """The ego poses of a sequence's frames (the seeded replay of its option)."""
        from wzbench.wave.replay import replay_poses

        opt = next(o for o in self._layout.trajectory_options if o.option_id == seq.option_id)
        return replay_poses(opt.points, np.random.default_rng(seq.seed), self._layout.work_zone.approach_speed,
                            self.cfg.frame_dt)

    def run(self, seq: Sequence, frames: list[int]) -> list[dict]:
        todo = [i for i in frames if not (self.out / "annotations" / f"{seq.frame_name(i)}.json").exists()]
        if not todo:
            return []
        self._load(seq)
        return self.write_frames(seq, self.poses(seq), todo)

    def write_frames(self, seq: Sequence, poses: list, todo: list[int]) -> list[dict]:
        """Render, annotate and write frames `todo` of a sequence at `poses` (its layout already loaded)."""
        from wzbench.wave.annotate import annotate

        lay = self._layout
        time_of_day, rain = schema.split_condition(seq.condition)
        records = []
        for i in todo:
            pose = poses[i]
            name = seq.frame_name(i)
            depth = None
            if self.cfg.sensors:
                cap = self._rig.capture(pose.as_tuple(), i, **self.motion(pose))
                depth = cap["depth"]
                _atomic_bytes(self.out / "images" / f"{name}.png", _png_bytes(cap["rgb"]))
                if "lidar" in cap:
                    _atomic_bytes(self.out / "raster" / f"{name}.png", _png_bytes(cap["raster_u8"]))
                    _atomic_bytes(self.out / "lidar" / f"{name}.npz",
                                  _npz_bytes(points=cap["lidar"].astype(np.float32), tags=cap["lidar_tags"]))
            md = {"frame_id": i, "workzone_scenario_number": seq.layout_key, "Time": time_of_day, "Rain": rain,
                  "Work_zone_object": seq.device_type, "condition": seq.condition, "town": seq.town,
                  "family": seq.family, "layout_id": seq.layout_key, "layout_seed": seq.layout_seed,
                  "option_id": seq.option_id, "split": seq.split, "sequence": seq.key,
                  "ego": {"x": round(pose.x, 4), "y": round(pose.y, 4), "yaw_deg": round(math.degrees(pose.yaw), 4),
                          "speed": round(pose.speed, 3), "lateral_offset": round(pose.lateral, 4)},
                  "camera": self.camera.to_dict(), "occlusion": "depth" if depth is not None else "analytic",
                  "device_types_present": sorted({d.type for d in lay.devices})}
            if self.source:
                md["source"] = self.source
            doc = annotate(self._scene, pose.as_tuple(), self.camera, seq.option_id, depth=depth, metadata=md,
                           image_name=f"{name}.png")
            _atomic_bytes(self.out / "annotations" / f"{name}.json", json.dumps(doc, separators=(",", ":")).encode())
            records.append(_record(doc))
        return records

    def motion(self, pose) -> dict:
        """What the camera takes from a pose besides its place: under `physical` the ego's speed and yaw rate and
        the frame's traffic, for the weather effects of a run (docs/weather.md); under `carla` nothing, so its
        frames stay those of the empty road they always were (no traffic drawn, the model has no motion effects)."""
        if self.cfg.weather_model != "physical":
            return {}
        return {"speed": pose.speed, "yaw_rate": pose.yaw_rate, "traffic": pose.traffic}

    def close(self):
        if self._rig is not None:
            self._rig.close()
            self._rig = None


def _record(doc: dict) -> dict:
    md = doc["metadata"]
    n_traj = sum(b["boundary_type"] == schema.TRAJECTORY for b in doc["boundaries"])
    return {"town": md["town"], "condition": md["condition"], "device": md["Work_zone_object"], "split": md["split"],
            "family": md["family"], "multi": n_traj >= 2}


# ---------------------------------------------------------------- driver

_WORKER: SequenceWorker | None = None


def _init_worker(cfg: GenConfig, out: str) -> None:
    global _WORKER
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER = SequenceWorker(cfg, Path(out))


def _init_pool_worker(cfg: GenConfig, out: str) -> None:
    import faulthandler

    faulthandler.enable()  # a crash in native code (the GL driver) prints the worker's Python stack to stderr
    _init_worker(cfg, out)


def _run_unit(unit: tuple[Sequence, list[int]]) -> list[dict]:
    """The records of the frames this call wrote (finished frames are skipped)."""
    seq, frames = unit
    return _WORKER.run(seq, frames)


class WorkerDied(RuntimeError):
    """A generation worker process kept dying (the frames written so far are kept; a rerun resumes)."""


def run_parallel(fn, units: list, workers: int, on_done, initializer=None, initargs=(),
                 restarts: int = WORKER_RESTARTS) -> None:
    """`fn(unit)` for every unit on `workers` spawned processes; `on_done(result)` per finished unit.

    A worker that dies (a crash in the GL driver, the OOM killer) breaks the pool; the units it had not
    finished are run again on a fresh pool (their finished frames are skipped), up to `restarts` times.
    """
    import multiprocessing as mp
    import sys
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    todo = list(range(len(units)))
    for attempt in range(restarts + 1):
        done: set[int] = set()
        try:
            with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=initializer,
                                     initargs=initargs) as pool:
                futures = {pool.submit(fn, units[i]): i for i in todo}
                pending = set(futures)
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in finished:
                        result = f.result()  # raises BrokenProcessPool when a worker died
                        done.add(futures[f])
                        on_done(result)
            return
        except BrokenProcessPool:
            todo = [i for i in todo if i not in done]
            print(f"wave generate: a worker process died; {len(todo)} units left, "
                  f"restarting the pool (restart {attempt + 1} of {restarts})", file=sys.stderr)
    raise WorkerDied(f"wave generate: worker processes died {restarts + 1} times; what was written so far is kept; "
                     "rerun the same command to resume")


def generate(cfg: GenConfig, out: str | Path, limit: int | None = None, workers: int = 1,
             progress: bool = True) -> dict:
    out = Path(out)
    for sub in ("annotations",) + (("images", "lidar", "raster") if cfg.sensors else ()):
        (out / sub).mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    plan = build_plan(cfg, progress=progress)
    chosen = select_frames(plan, limit)
    units = [(plan[i], frames) for i, frames in sorted(chosen.items())]
    total = sum(len(f) for _, f in units)
    done_before = sum(1 for s, fr in units for i in fr if (out / "annotations" / f"{s.frame_name(i)}.json").exists())
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=done_before, desc="wave generate", unit="frame", smoothing=0.05)
    t1 = time.perf_counter()
    written = 0

    def on_done(recs: list[dict]) -> None:
        nonlocal written
        written += len(recs)
        if bar is not None:
            bar.update(len(recs))

    if workers <= 1:
        _init_worker(cfg, str(out))
        try:
            for u in units:
                on_done(_run_unit(u))
        finally:
            _WORKER.close()
    else:
        run_parallel(_run_unit, units, workers, on_done, _init_pool_worker, (cfg, str(out)))
    if bar is not None:
        bar.close()
    gen_s = time.perf_counter() - t1
    manifest = write_manifest(out, cfg, plan, chosen, limit)
    manifest["run"] = {"frames_written": written, "frames_skipped": done_before, "seconds": round(gen_s, 3),
                       "plan_seconds": round(t1 - t0, 3),
                       "frames_per_s": round(written / gen_s, 2) if gen_s > 0 and written else None,
                       "workers": workers}
    return manifest


def write_manifest(out: Path, cfg: GenConfig, plan: list[Sequence], chosen: dict, limit) -> dict:
    from collections import Counter

    counts = {k: Counter() for k in ("town", "condition", "device", "split", "family")}
    multi = 0
    frames = 0
    splits: dict[str, list[str]] = {"train": [], "val": [], "ood": []}
    layouts: dict[str, set] = {"train": set(), "val": set(), "ood": set()}
    for i, idx in sorted(chosen.items()):
        s = plan[i]
        for f in idx:
            p = out / "annotations" / f"{s.frame_name(f)}.json"
            if not p.exists():
                continue
            rec = _record(json.loads(p.read_text()))
            frames += 1
            multi += rec["multi"]
            for k in counts:
                counts[k][rec[k]] += 1
            splits[s.split].append(s.frame_name(f))
            layouts[s.split].add(s.layout_key)
    manifest = {
        "format": "wzbench-wave-1", "schema": "bfpp.md sec. 1 (+ wzbench extension keys)",
        "frames": frames, "multi_option_frames": multi,
        "counts": {k: dict(sorted(v.items())) for k, v in counts.items()},
        "config": {**asdict(cfg), "limit": limit},
        "sequences": len(plan), "layout_seed_base": (TRAIN_SEED_BASE + cfg.seed) * 100_000,
        "split_rule": f"town01/town10: layout k % {VAL_EVERY} == {VAL_EVERY - 1} -> val, else train; "
                      f"town02-05 -> ood",
        "layouts": {k: sorted(v) for k, v in layouts.items()},
    }
    tmp = out / ".manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1))
    os.replace(tmp, out / "manifest.json")
    tmp = out / ".splits.json.tmp"
    tmp.write_text(json.dumps({"rule": manifest["split_rule"], "layouts": manifest["layouts"], "frames": splits}))
    os.replace(tmp, out / "splits.json")
    return manifest
