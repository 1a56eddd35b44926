"""BF++-Camera and BF++-Camera+LiDAR closed-loop agents (sensor track).

Camera (and, for the LiDAR variant, the perception LiDAR's raster) -> BF++ -> two trajectory options ->
route-command masking -> lane snapping (the midpoint of a consistent predicted lane pair, not within 25 m of
a detected work zone) -> the exact BF++ controller (agents/control.py: pure pursuit 6 m on the selected
centre line, utility-LiDAR speed governor). Localisation for the route command is GNSS + compass only.
Decision rate 10 Hz; one intra-op thread; inference on ONNX Runtime by default (agents/onnx_backend.py);
backend `onnx_int8` runs `<weights stem>_int8.onnx` beside the weights, made by `wzbench-train quantize`
(agents/bfpp/quantize.py).

Config keys (``--agent-config``, wzbench.api.config): ``weights`` (a .pt file; default the shipped
agents/weights/bfpp_<cam|lidar>_tiny.pt) and ``backend`` (auto | onnx | onnx_int8 | torch). Documented overrides,
printed when used: $WZBENCH_BFPP_CAMERA_WEIGHTS / $WZBENCH_BFPP_CAMERA_LIDAR_WEIGHTS and $WZBENCH_BACKEND.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from agents.bfpp.calibrate import merge_of, thresholds_of
from agents.bfpp.decode import ANCHORS, DECODED_OUTPUTS, decode, reference_offset, select_option
from agents.bfpp.quantize import checked_int8, graph_inputs
from agents.bfpp.train import load_model
from agents.training import normalise
from agents.weights_config import WeightsConfig
from agents.onnx_backend import onnx_model, weights_provenance
from agents.control import BFPPController
from wzbench.api.frames import gnss_to_xy, yaw_from_compass
from wzbench.api.route_plan import COMMAND_NAMES, RouteTracker
from wzbench.api.sensors import CAMERA, GNSS, IMU, LIDAR, SENSORS, SPEEDOMETER, SensorSpec
from wzbench.control import Control
from wzbench.errors import InputError
from wzbench.filecache import file_sha256

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
DEFAULT_WEIGHTS = {"camera": WEIGHTS_DIR / "bfpp_cam_tiny.pt", "camera_lidar": WEIGHTS_DIR / "bfpp_lidar_tiny.pt"}


def weights_file(variant: str, weights: str | None = None) -> Path:
    """The BF++ weights a variant drives with: the config's `weights`, else the shipped file; InputError when it
    does not exist."""
    if variant not in DEFAULT_WEIGHTS:
        raise InputError("agent config", "variant", f"unknown {variant!r} (allowed: {', '.join(DEFAULT_WEIGHTS)})")
    path = Path(weights or DEFAULT_WEIGHTS[variant])
    if not path.exists():
        raise InputError(str(path), "<file>", "BF++ weights not found (train with `wzbench-train bfpp`)")
    return path


class BFPPAgent(WeightsConfig):
    track = SENSORS
    decision_hz = 10.0
    VARIANT = "camera"
    CONFIG_ENV = {"weights": "WZBENCH_BFPP_CAMERA_WEIGHTS", "backend": "WZBENCH_BACKEND"}

    @classmethod
    def weights_path(cls, weights: str | None) -> Path:
        return weights_file(cls.VARIANT, weights)

    @classmethod
    def check_config(cls, config: dict) -> None:
        """Before any route: the keys, the weights file, the backend and, for onnx_int8, its int8 graph."""
        super().check_config(config)
        checked_int8(cls.weights_path(config.get("weights")), config.get("backend"))

    @classmethod
    def weights_files(cls, config: dict) -> list[Path]:
        weights = cls.weights_path(config.get("weights"))
        return [weights] + [p for p in [checked_int8(weights, config.get("backend"))] if p is not None]

    def __init__(self, variant: str = "camera", weights: str | None = None, threads: int = 1,
                 backend: str | None = None, **_):
        self.weights = weights_file(variant, weights)
        self.variant = variant
        torch.set_num_threads(max(1, int(threads)))
        self.model, ck = load_model(self.weights)
        self.thresholds = thresholds_of(ck)  # objectness per type (calibrated on the training split, if stored)
        self.merge = merge_of(ck)  # duplicate-merge radii chosen with them ({}: none)
        self.cfg = self.model.cfg
        names, example = graph_inputs(self.cfg)
        int8 = checked_int8(self.weights, backend)
        self.onnx = onnx_model(backend, self.weights, self.model, example, names, DECODED_OUTPUTS, int8=int8)
        self.backend = "torch" if self.onnx is None else "onnx_int8" if int8 is not None else "onnx"
        # recorded in each route's record (wzbench.api.contract.provenance_of): which weights drove it
        extra = {"int8": int8.name, "int8_sha256": file_sha256(int8)} if int8 is not None else {}
        self.provenance = weights_provenance(self.weights, self.backend, decode_thresholds=dict(self.thresholds),
                                             **({"decode_merge": dict(self.merge)} if self.merge else {}), **extra)
        self.controller = BFPPController()
        self.tracker: RouteTracker | None = None
        self.snapped = False  # whether the last decision's aim point came from lane snapping
        self.seen: tuple[list[dict], dict | None] = ([], None)  # last decision's entities and chosen option

    def sensors(self) -> list[SensorSpec]:
        cam = SensorSpec(CAMERA, "rgb_front", x=1.6, y=0.0, z=1.7, pitch=-15.0, width=self.cfg.image_width,
                         height=self.cfg.image_height, fov=self.cfg.fov_deg)
        specs = [cam, SensorSpec(LIDAR, "lidar_utility", params={"preset": "utility"}),
                 SensorSpec(GNSS, "gnss"), SensorSpec(IMU, "imu"), SensorSpec(SPEEDOMETER, "speed")]
        if self.cfg.use_lidar:
            specs.append(SensorSpec(LIDAR, "lidar_perception", x=1.6, y=0.0, z=1.7,
                                    params={"preset": "perception", "raster_camera": "rgb_front"}))
        return specs

    def setup(self, plan, config=None) -> None:
        self.tracker = RouteTracker(plan)

    def _inputs(self, bgra: np.ndarray, raster: np.ndarray | None) -> tuple[torch.Tensor, torch.Tensor | None]:
        rgb = torch.from_numpy(np.ascontiguousarray(bgra[..., 2::-1])).permute(2, 0, 1).float().div_(255.0)
        lidar = None
        if self.cfg.use_lidar and raster is not None:
            lidar = torch.from_numpy(np.ascontiguousarray(raster, dtype=np.float32))
            if lidar.shape[-1] == 3:
                lidar = lidar.permute(2, 0, 1)
            lidar = lidar[None]
        return normalise(rgb)[None], lidar

    @torch.no_grad()
    def predict(self, bgra: np.ndarray, raster: np.ndarray | None = None) -> list[dict]:
        image, lidar = self._inputs(bgra, raster)
        if self.onnx is not None and (lidar is not None or not self.cfg.use_lidar):  # the graph needs its inputs
            arrays = self.onnx(image.numpy(), *([lidar.numpy()] if lidar is not None else []))
            out = {k: torch.from_numpy(a) for k, a in zip(DECODED_OUTPUTS, arrays)}
        else:
            out = self.model(image, lidar)
        return decode(out, 0, obj_threshold=self.thresholds, merge=self.merge)

    def run_step(self, obs, timestamp: float) -> Control:
        _, bgra = obs["rgb_front"]
        raster = obs["lidar_perception"][1]["raster"] if self.cfg.use_lidar else None
        ents = self.predict(bgra, raster)
        _, gnss = obs["gnss"]
        _, imu = obs["imu"]
        (x, y), = gnss_to_xy(np.asarray(gnss)[None])
        _, command = self.tracker.step(float(x), float(y), yaw_from_compass(float(imu[-1])))
        name = COMMAND_NAMES.get(command, "LANEFOLLOW")
        if name in ("CHANGELANELEFT", "CHANGELANERIGHT", "VOID"):
            name = "LANEFOLLOW"
        option = select_option(ents, name)
        self.seen = (ents, option)
        y_aim, self.snapped = reference_offset(ents, option, BFPPController.LOOKAHEAD)
        steer = self.controller.steer(y_aim)
        _, pts = obs["lidar_utility"]
        v = float(obs["speed"][1]["speed"])
        v_des = BFPPController.governor(pts[:, :3]) if len(pts) else BFPPController.V_NOM
        throttle, brake = BFPPController.actuation(v_des, v)
        return Control(throttle=float(throttle), steer=float(np.clip(steer, -1, 1)), brake=float(brake))

    def debug_overlay(self) -> dict:
        """What the last decision saw, for `wzbench run --videos` (the optional recording hook): the lane and
        work-zone boundaries above their thresholds and both trajectory options with their confidences, on the
        ground in the vehicle frame (forward, right m); the option driven is marked `selected`."""
        ents, chosen = self.seen
        curves = []
        for e in ents:
            lo, hi = float(min(e["range"])), float(max(e["range"]))
            in_range = (ANCHORS >= lo - 1e-6) & (ANCHORS <= hi + 1e-6)
            keep = in_range & np.asarray(e["vis"], bool)  # visible anchors; the whole range if under 4 (decode)
            if keep.sum() < 4:
                keep = in_range
            if keep.sum() < 2:
                continue
            label = f"option {e['option']}" if e["type"] == "trajectory" else e["type"]
            curves.append({"kind": e["type"], "label": label, "score": float(e["score"]),
                           "selected": e is chosen,
                           "points": np.column_stack([ANCHORS[keep], np.asarray(e["y"])[keep]]).tolist()})
        return {"curves": curves, "snapped": bool(self.snapped)}

    def destroy(self) -> None:
        self.model = None


class BFPPCameraAgent(BFPPAgent):
    """Registry `bfpp_cam`."""

    VARIANT = "camera"

    def __init__(self, **kw):
        super().__init__(variant="camera", **kw)


class BFPPCameraLidarAgent(BFPPAgent):
    """Registry `bfpp_lidar` (alias `bfpp_camlidar`)."""

    VARIANT = "camera_lidar"
    CONFIG_ENV = {"weights": "WZBENCH_BFPP_CAMERA_LIDAR_WEIGHTS", "backend": "WZBENCH_BACKEND"}

    def __init__(self, **kw):
        super().__init__(variant="camera_lidar", **kw)
