"""`wzbench wave dagger`: frames from the states an agent itself reaches, labelled like every other frame.

DAgger-style data aggregation (Ross et al. 2011): an agent drives the dataset's training layouts closed loop
(the simulator of the benchmark, traffic on, the sim weather matching the frame condition's time of day);
every `frame_dt` seconds its pose is kept. Each kept pose is then rendered and annotated exactly as a replay
frame (wzbench.wave.generate.SequenceWorker.write_frames): lane and work-zone boundaries from the layout, the
driving centre line = the route's trajectory option from the ego's place on it. So where the agent drifts off
the option or stops in front of a taper, the frame teaches the way back.

A rollout ends at the end of the option (minus the 32 m centre-line window), when the ego has stood still
for `stuck_s` seconds, when it is more than `max_offset` m off the option, or after `max_s` seconds. With
`takeovers` > 0 a stuck agent is first relieved by the privileged expert for `takeover_s` seconds (that many
times), so the states past its first failure are reached as well (DAgger's mixture policy). Of each spell of
standing still only the first `still_frames` poses are kept (default 1): a stuck agent would otherwise leave
~8 copies of one view per stop, over-weighting it in training (the trajectory hash still covers every pose).

Plan: the dataset's own layouts (wzbench.wave.generate.training_layout, same seeds, so the same train / val
split), filtered by family; `rollouts` rollouts per layout, each under its own condition and seed. Sequence
keys end in ``_a<r>`` (replays: ``_r<r>``). Each rollout's poses are written to ``rollouts/<key>.json``
before its frames, so a rerun neither drives again nor rewrites finished frames (resume); the frames carry
``metadata.source = "rollout:<agent>"``. Deterministic: the simulator and the agent are, for a seed. Under the
`physical` weather model the rollout file also keeps each pose's yaw rate and traffic (``motion``), so its
frames get the camera weather effects of the closed-loop frame of that state (docs/weather.md).
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np

from wzbench import geometry as G
from wzbench.api.config import parse_agent_config
from wzbench.clock import DT
from wzbench.scenarios import model as M
from wzbench.wave import generate as GEN
from wzbench.wave import schema
from wzbench.wave.replay import END_MARGIN, Pose, TrafficCar

STUCK_SPEED = 0.3  # m/s
SIM_WEATHER = {"day": "clear_day", "dusk": "foggy_dusk", "night": "storm_night"}


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
    agent: str = "bfpp_cam"
    families: tuple[str, ...] = M.FAMILIES
    rollouts: int = 2
    stuck_s: float = 3.0
    max_s: float = 180.0
    max_offset: float = 8.0
    splits: tuple[str, ...] = ("train", "val")
    takeovers: int = 0  # times the expert takes over from a stuck agent, for takeover_s each, before it ends
    takeover_s: float = 5.0
    still_frames: int = 1  # frames kept per spell of standing still (0: all); the rest repeat one view
    agent_config: str | None = None  # --agent-config: a JSON object inline or a file's path (wzbench.api.config)


def sim_weather(condition: str) -> str:
    """The benchmark weather id for a dataset condition (by its time of day)."""
    return SIM_WEATHER[schema.split_condition(condition)[0]]


def build_plan(cfg: GEN.GenConfig, rc: RolloutConfig) -> list[GEN.Sequence]:
    """One Sequence per (layout of a wanted family and split, rollout); n_frames is 0 until driven."""
    from wzbench.api.map_track import route_option

    seqs = []
    for k in range(cfg.layouts_per_town):
        for town in cfg.towns:
            split = GEN.split_of(town, k)
            fams = GEN.town_families(town)
            if split not in rc.splits or fams[k % len(fams)] not in rc.families:
                continue
            lay = GEN.training_layout(town, k, cfg.devices, cfg.seed)
            opt = route_option(lay)
            oi = [o.option_id for o in lay.trajectory_options].index(opt.option_id)
            for r in range(rc.rollouts):
                cond = cfg.conditions[(k * 4 + r * 5 + 3 + M.TOWNS.index(town)) % len(cfg.conditions)]
                seed = int(np.random.SeedSequence([cfg.seed, M.TOWNS.index(town), k, 1000 + oi, r])
                           .generate_state(1)[0])
                seqs.append(GEN.Sequence(town, k, lay.family, lay.device_type, lay.seed, opt.option_id, opt.command,
                                         r, cond, seed, split, 0, kind="a"))
    return seqs


def pose_of(world, station: float, lateral: float) -> Pose:
    """The ego's pose in `world` now, with what its camera's renderer takes from the world besides the place: the
    yaw rate (the renderer's bicycle-model rate, wzbench.sensors.renderer) and the traffic."""
    from wzbench.sim.vehicle import yaw_rate

    ego = world.ego
    traffic = tuple(TrafficCar(int(v.vehicle_id), float(v.x), float(v.y), float(v.yaw), float(v.speed),
                               float(v.length), float(v.width)) for v in world.traffic)
    return Pose(float(ego.x), float(ego.y), float(ego.yaw), float(ego.speed), station, lateral,
                yaw_rate(float(ego.speed), float(ego.steer_angle)), traffic)


def rollout(layout: M.Layout, spec, option_id: str, weather_id: str, seed: int, frame_dt: float,
            rc: RolloutConfig, weather_model: str = "carla") -> tuple[list[Pose], dict]:
    """Drive `layout` with the agent; (poses every frame_dt s, info {end, seconds, expert_frames, hash,
    provenance}). With rc.takeovers, a stuck agent is relieved by the privileged expert (registry `expert`) for
    rc.takeover_s seconds, up to rc.takeovers times (a mixture policy, as DAgger's beta), so the states after
    the first failure are reached too; the agent keeps being called meanwhile, its controls unused.

    The loop is the benchmark's: an Episode (wzbench.runner.episode) ticks the world, AgentSessions
    (wzbench.runner.session) drive the agent and the expert, so an agent faults here as it would in a run."""
    from wzbench.api.registry import resolve_agent
    from wzbench.runner.episode import Episode
    from wzbench.runner.session import AgentSession, route_config

    episode = Episode(layout, seed, weather_id, weather_model=weather_model)
    world = episode.world
    config = route_config(spec.config(parse_agent_config(rc.agent_config), announce=False), seed, -1, weather_id)
    sessions = [AgentSession(spec, config)]
    if rc.takeovers:
        expert = resolve_agent("expert")
        sessions.append(AgentSession(expert, route_config(expert.config(), seed, -1, weather_id)))
    frame_every = max(1, int(round(frame_dt / DT)))
    pts = G.resample(next(o for o in layout.trajectory_options if o.option_id == option_id).points, 1.0)
    total = G.cumulative_length(pts)[-1] - END_MARGIN
    digest = hashlib.sha256()
    poses: list[Pose] = []
    by_expert: list[int] = []
    still, tick, end = 0.0, 0, "time"
    standing = 0  # consecutive frame instants standing still
    takeovers, expert_until = rc.takeovers, -1.0
    with contextlib.ExitStack() as stack:
        for session in sessions:
            stack.enter_context(session)
            stack.callback(session.close)
            session.open(episode.plan, world, layout, weather_id, seed)
        agent, expert = sessions[0], (sessions[1] if rc.takeovers else None)
        while tick * DT < rc.max_s:
            ego = world.ego
            _, s, lat, _ = G.project_points(pts, np.array([[ego.x, ego.y]]))
            station, lateral = float(s[0]), float(lat[0])
            if station >= total:
                end = "option end"
                break
            if abs(lateral) > rc.max_offset:
                end = "off the option"
                break
            expert_driving = tick * DT < expert_until
            control = agent.step(tick)
            if expert_driving:
                control = expert.step(tick)
            if tick % frame_every == 0:
                standing = standing + 1 if ego.speed < STUCK_SPEED else 0
                if not rc.still_frames or standing <= rc.still_frames:
                    if expert_driving:
                        by_expert.append(len(poses))
                    poses.append(pose_of(world, station, lateral))
                digest.update(np.array([ego.x, ego.y, ego.yaw, ego.speed], np.float64).tobytes())
            episode.step(control)
            tick += 1
            still = still + DT if world.ego.speed < STUCK_SPEED and tick * DT > 2.0 else 0.0
            if still >= rc.stuck_s and tick * DT >= expert_until:
                if not takeovers:
                    end = "stuck"
                    break
                takeovers -= 1
                expert_until, still = tick * DT + rc.takeover_s, 0.0
        provenance = agent.provenance
    return poses, {"end": end, "seconds": round(tick * DT, 2), "expert_frames": by_expert,
                   "hash": digest.hexdigest(), "provenance": provenance}


def driver_identity(cfg: GEN.GenConfig, rc: RolloutConfig) -> dict:
    """What decides a rollout's poses besides its seed: the agent, its weights files named by WZBENCH_*_WEIGHTS
    (sha256) or by its --agent-config (the config and its weights' sha256), the rollout rules and the frame
    rate. A folder's rollouts must all share it. Files an agent loads by itself (a registry agent's shipped
    weights) are not part of it: each rollout file records them (`provenance`, with their sha256), so check
    those before extending a folder after the weights changed."""
    import os

    from wzbench.api.registry import resolve_agent

    weights = {}
    for key in sorted(k for k in os.environ if k.startswith("WZBENCH_") and k.endswith("_WEIGHTS")):
        path = Path(os.environ[key])
        weights[key] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else str(path)
    identity = {"agent": rc.agent, "weights_env": weights, "stuck_s": rc.stuck_s, "max_s": rc.max_s,
                "max_offset": rc.max_offset, "takeovers": rc.takeovers, "takeover_s": rc.takeover_s,
                "still_frames": rc.still_frames, "frame_dt": cfg.frame_dt}
    config = parse_agent_config(rc.agent_config)
    if config:  # folders driven without one keep the identity they were written with
        spec = resolve_agent(rc.agent)
        identity["agent_config"] = config
        identity["weights"] = {str(p): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else None
                               for p in spec.weights_files(spec.config(config, announce=False))}
    return identity


def check_identity(out: Path, identity: dict) -> None:
    """Record the driver identity in OUT/rollouts/driver.json, or refuse (one line) a folder driven otherwise."""
    from wzbench.errors import InputError

    path = out / "rollouts" / "driver.json"
    if path.exists():
        old = {"still_frames": 0, **json.loads(path.read_text())}  # folders from before the rule kept every pose
        if old != identity:
            diff = ", ".join(f"{k}: {old.get(k)!r} -> {v!r}" for k, v in identity.items() if old.get(k) != v)
            raise InputError(str(path), "driver", f"this folder's rollouts were driven otherwise ({diff}); "
                                                  "use a new --out")
        return
    GEN._atomic_bytes(path, json.dumps(identity, indent=1).encode())


def _pose_doc(p: Pose) -> list[float]:
    return [p.x, p.y, p.yaw, p.speed, p.station, p.lateral]


def _motion_doc(p: Pose) -> list:
    """A pose's yaw rate and traffic (TrafficCar fields in order) for the rollout file's `motion`."""
    return [p.yaw_rate, [[c.vehicle_id, c.x, c.y, c.yaw, c.speed, c.length, c.width] for c in p.traffic]]


def poses_doc(poses: list[Pose], motion: bool) -> dict:
    """A rollout file's `poses` (x, y, yaw, speed, station, lateral) and, with `motion`, their yaw rate and
    traffic (`motion`: what a physical frame renders besides the place)."""
    doc = {"poses": [_pose_doc(p) for p in poses]}
    if motion:
        doc["motion"] = [_motion_doc(p) for p in poses]
    return doc


def poses_from_doc(doc: dict) -> list[Pose]:
    """A rollout file's poses, with their yaw rate and traffic where it kept them (`motion`, physical folders)."""
    poses = [Pose(*v) for v in doc["poses"]]
    if "motion" not in doc:
        return poses
    return [dataclasses.replace(p, yaw_rate=rate, traffic=tuple(TrafficCar(*c) for c in cars))
            for p, (rate, cars) in zip(poses, doc["motion"])]


class RolloutWorker(GEN.SequenceWorker):
    """A SequenceWorker whose poses come from an agent's rollout (cached in rollouts/<key>.json)."""

    def __init__(self, cfg: GEN.GenConfig, out: Path, rc: RolloutConfig):
        from wzbench.api.registry import resolve_agent

        super().__init__(cfg, out)
        self.rc = rc
        self.spec = resolve_agent(rc.agent)
        self.source = f"rollout:{rc.agent}"
        (out / "rollouts").mkdir(parents=True, exist_ok=True)

    def _cached(self, seq: GEN.Sequence) -> list[Pose] | None:
        path = self.out / "rollouts" / f"{seq.key}.json"
        return poses_from_doc(json.loads(path.read_text())) if path.exists() else None

    def _drive(self, seq: GEN.Sequence) -> list[Pose]:
        """Drive the rollout now (its layout loaded) and write its poses to rollouts/<key>.json."""
        poses, info = rollout(self._layout, self.spec, seq.option_id, sim_weather(seq.condition), seq.seed,
                              self.cfg.frame_dt, self.rc, self.cfg.weather_model)
        doc = {"sequence": seq.key, "plan": dataclasses.asdict(seq), "agent": self.rc.agent, "condition": seq.condition,
               "sim_weather": sim_weather(seq.condition), "seed": seq.seed, **info,
               **poses_doc(poses, motion=self.cfg.weather_model == "physical")}  # carla frames use no motion
        GEN._atomic_bytes(self.out / "rollouts" / f"{seq.key}.json", json.dumps(doc, default=str).encode())
        return poses

    def poses(self, seq: GEN.Sequence) -> list[Pose]:
        """The rollout's poses: read back from rollouts/<key>.json, else driven now and written there."""
        cached = self._cached(seq)
        return cached if cached is not None else self._drive(seq)

    def run(self, seq: GEN.Sequence, frames=None) -> list[dict]:
        def todo(poses):
            return [i for i in range(len(poses))
                    if not (self.out / "annotations" / f"{seq.frame_name(i)}.json").exists()]

        poses = self._cached(seq)
        if poses is not None and not todo(poses):
            return []  # finished: no layout, sensor rig or agent is set up
        self._load(seq)
        if poses is None:
            poses = self._drive(seq)
        missing = todo(poses)
        return self.write_frames(seq, poses, missing) if missing else []


_WORKER: RolloutWorker | None = None


def _init_worker(cfg: GEN.GenConfig, out: str, rc: RolloutConfig) -> None:
    global _WORKER
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER = RolloutWorker(cfg, Path(out), rc)


def _init_pool_worker(cfg: GEN.GenConfig, out: str, rc: RolloutConfig) -> None:
    import faulthandler

    faulthandler.enable()  # a crash in native code (the GL driver) prints the worker's Python stack to stderr
    _init_worker(cfg, out, rc)


def _run_unit(seq: GEN.Sequence) -> list[dict]:
    return _WORKER.run(seq)


def _earlier_sequences(out: Path, planned: set[str]) -> list[GEN.Sequence]:
    """Sequences driven into `out` by earlier runs with other --families / --splits / --rollouts, so the
    manifest and splits.json list every frame of the folder, not only this run's."""
    seqs = []
    for path in sorted((out / "rollouts").glob("*.json")):
        if path.name == "driver.json" or path.stem in planned:
            continue
        doc = json.loads(path.read_text())
        if "plan" in doc:
            seqs.append(GEN.Sequence(**doc["plan"]))
    return seqs


def generate(cfg: GEN.GenConfig, rc: RolloutConfig, out: str | Path, workers: int = 1,
             progress: bool = True) -> dict:
    """Drive, render and annotate every planned rollout into `out`; returns the manifest."""
    import time

    out = Path(out)
    for sub in ("annotations", "rollouts") + (("images", "lidar", "raster") if cfg.sensors else ()):
        (out / sub).mkdir(parents=True, exist_ok=True)
    check_identity(out, driver_identity(cfg, rc))
    plan = build_plan(cfg, rc)
    if not plan:
        from wzbench.errors import InputError

        raise InputError("--families", ",".join(rc.families), "no dataset layout of these families and splits")
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan), desc="wave dagger", unit="rollout")
    written = 0

    def on_done(recs: list[dict]) -> None:
        nonlocal written
        written += len(recs)
        if bar is not None:
            bar.update(1)

    t0 = time.perf_counter()
    if workers <= 1:
        _init_worker(cfg, str(out), rc)
        try:
            for seq in plan:
                on_done(_run_unit(seq))
        finally:
            _WORKER.close()
    else:
        GEN.run_parallel(_run_unit, plan, workers, on_done, _init_pool_worker, (cfg, str(out), rc))
    if bar is not None:
        bar.close()
    seconds = time.perf_counter() - t0
    driven, ends = [], {}
    for seq in plan + _earlier_sequences(out, {s.key for s in plan}):
        doc = json.loads((out / "rollouts" / f"{seq.key}.json").read_text())
        driven.append(dataclasses.replace(seq, n_frames=len(doc["poses"])))
        ends[doc["end"]] = ends.get(doc["end"], 0) + 1
    chosen = {i: list(range(s.n_frames)) for i, s in enumerate(driven)}
    manifest = GEN.write_manifest(out, cfg, driven, chosen, None)
    manifest["rollouts"] = {**{k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(rc).items()},
                            "sequences": len(plan), "ends": dict(sorted(ends.items()))}
    manifest["run"] = {"frames_written": written, "seconds": round(seconds, 1), "workers": workers}
    GEN._atomic_bytes(out / "manifest.json", json.dumps(manifest, indent=1).encode())
    return manifest
