"""TF++-style closed-loop agent (sensor track).

Camera (192x108 by default) + the perception LiDAR's bird's-eye grid -> TFPP -> 10 path checkpoints and a
target-speed distribution -> TF++'s controller (agents/tfpp/controller.py: steering PID on the angle to the
aim point, speed PID on the expected target speed). The route command (GNSS + compass localisation on the
route plan, RouteTracker) conditions the model; no other route information reaches it. Decision rate 10 Hz
(as BF++), one intra-op thread, ONNX Runtime by default (agents/onnx_backend.py).

Config keys (``--agent-config``, wzbench.api.config): ``weights`` (default agents/weights/tfpp_tiny.pt) and
``backend`` (auto | onnx | torch); documented overrides, printed when used: $WZBENCH_TFPP_WEIGHTS, $WZBENCH_BACKEND.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from agents.training import normalise
from agents.onnx_backend import onnx_model, weights_provenance
from agents.tfpp.bev import bev_grid
from agents.tfpp.controller import TFPPController
from agents.tfpp.data import command_index
from agents.tfpp.train import load_model
from agents.weights_config import WeightsConfig
from wzbench.api.frames import gnss_to_xy, yaw_from_compass
from wzbench.api.route_plan import COMMAND_NAMES, RouteTracker
from wzbench.api.sensors import CAMERA, GNSS, IMU, LIDAR, SENSORS, SPEEDOMETER, SensorSpec
from wzbench.control import Control
from wzbench.errors import InputError

DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "tfpp_tiny.pt"


def weights_file(weights: str | None = None) -> Path:
    """The config's `weights`, else the shipped file; InputError when it does not exist."""
    path = Path(weights or DEFAULT_WEIGHTS)
    if not path.exists():
        raise InputError(str(path), "<file>", "TF++-style weights not found (train with `wzbench-train tfpp`, "
                         "or name them: --agent-config '{\"weights\": PATH}')")
    return path


class TFPPAgent(WeightsConfig):
    track = SENSORS
    decision_hz = 10.0
    CONFIG_ENV = {"weights": "WZBENCH_TFPP_WEIGHTS", "backend": "WZBENCH_BACKEND"}

    @classmethod
    def weights_path(cls, weights: str | None) -> Path:
        return weights_file(weights)

    def __init__(self, weights: str | None = None, threads: int = 1, backend: str | None = None, **_):
        self.weights = weights_file(weights)
        torch.set_num_threads(max(1, int(threads)))
        self.backend_choice = backend
        self.model, _ = load_model(self.weights)
        self.cfg = self.model.cfg
        self._build_backend()
        self.controller = TFPPController()
        self.tracker: RouteTracker | None = None
        self.last: dict = {}

    def sensors(self) -> list[SensorSpec]:
        return [SensorSpec(CAMERA, "rgb_front", x=1.6, y=0.0, z=1.7, pitch=-15.0, width=self.cfg.image_width,
                           height=self.cfg.image_height, fov=self.cfg.fov_deg),
                SensorSpec(LIDAR, "lidar_perception", x=1.6, y=0.0, z=1.7, params={"preset": "perception"}),
                SensorSpec(GNSS, "gnss"), SensorSpec(IMU, "imu"), SensorSpec(SPEEDOMETER, "speed")]

    def setup(self, plan, config=None) -> None:
        self.tracker = RouteTracker(plan)
        self.controller = TFPPController()

    @property
    def provenance(self) -> dict:
        """Recorded in each route's record (wzbench.api.contract.provenance_of): which weights drove it."""
        return weights_provenance(self.weights, "onnx" if self.onnx is not None else "torch")

    def _build_backend(self) -> None:
        h, w = self.cfg.image_height, self.cfg.image_width
        example = (torch.zeros(1, 3, h, w), torch.from_numpy(bev_grid(np.zeros((0, 4), np.float32)))[None],
                   torch.zeros(1, dtype=torch.int64))
        self.onnx = onnx_model(self.backend_choice, self.weights, self.model, example, ("image", "bev", "command"),
                               ("path", "speed", "speed_logits"))
        self.backend = "onnx" if self.onnx is not None else "torch"

    @torch.no_grad()
    def predict(self, bgra: np.ndarray, lidar_points: np.ndarray, command: int) -> dict:
        rgb = torch.from_numpy(np.ascontiguousarray(bgra[..., 2::-1])).permute(2, 0, 1).float().div_(255.0)
        bev = torch.from_numpy(bev_grid(lidar_points))[None]
        image = normalise(rgb)[None]
        if self.onnx is not None:
            path, speed, logits = self.onnx(image.numpy(), bev.numpy(), np.array([command], dtype=np.int64))
            out = {"path": torch.from_numpy(path), "speed": torch.from_numpy(speed),
                   "speed_logits": torch.from_numpy(logits)}
        else:
            out = self.model(image, bev, torch.tensor([command]))
        return {"path": out["path"][0].numpy().astype(float), "speed": float(out["speed"][0]),
                "probs": out["speed_logits"][0].softmax(-1).numpy()}

    def run_step(self, obs, timestamp: float) -> Control:
        _, bgra = obs["rgb_front"]
        _, pts = obs["lidar_perception"]
        _, gnss = obs["gnss"]
        _, imu = obs["imu"]
        (x, y), = gnss_to_xy(np.asarray(gnss)[None])
        _, command = self.tracker.step(float(x), float(y), yaw_from_compass(float(imu[-1])))
        cmd = command_index(COMMAND_NAMES.get(command, "LANEFOLLOW"))
        pred = self.predict(bgra, pts, cmd)
        self.last = pred
        v = float(obs["speed"][1]["speed"])
        throttle, steer, brake = self.controller.control(pred["path"], pred["speed"], v)
        return Control(throttle=throttle, steer=float(np.clip(steer, -1, 1)), brake=brake)

    def destroy(self) -> None:
        self.model = None
