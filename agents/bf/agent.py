"""BF-DistinctPlanner and BF-IntegratedPlanner closed-loop agents (sensor track), for the BF ablation.

Camera -> BF -> trajectory options (the decoder's K hypotheses with pi_k, or the slots classified as
trajectories) -> the two most probable as BF++ entities -> the BF++ route-command masking
(agents.bfpp.decode.select_option) and the exact BF++ controller (agents/control.py BFPPController: pure
pursuit 6 m on the selected centre line, utility-LiDAR speed governor); localisation for the route command is
GNSS + compass. Everything but the perception model is BFPPAgent's, so the closed-loop ablation isolates the
model. Config key (``--agent-config``): ``weights`` (default agents/weights/bf_<variant>_tiny.pt); documented
override, printed when used: $WZBENCH_BF_DISTINCT_WEIGHTS / $WZBENCH_BF_INTEGRATED_WEIGHTS.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from agents.bf.decode import decode, trajectory_entities
from agents.bf.train import load_model
from agents.bfpp.agent import BFPPAgent
from agents.onnx_backend import weights_provenance
from agents.training import normalise
from agents.control import BFPPController
from wzbench.errors import InputError

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
DEFAULT_WEIGHTS = {"distinct": WEIGHTS_DIR / "bf_distinct_tiny.pt", "integrated": WEIGHTS_DIR / "bf_integrated_tiny.pt"}


def weights_file(variant: str, weights: str | None = None) -> Path:
    """The BF weights of a variant: the config's `weights`, else the shipped file; InputError when it does not
    exist."""
    if variant not in DEFAULT_WEIGHTS:
        raise InputError("agent config", "variant", f"unknown {variant!r} (allowed: {', '.join(DEFAULT_WEIGHTS)})")
    path = Path(weights or DEFAULT_WEIGHTS[variant])
    if not path.exists():
        raise InputError(str(path), "<file>", f"BF weights not found (train with `wzbench-train bf --model bf-{variant}`)")
    return path


class BFAgent(BFPPAgent):
    decision_hz = 10.0
    VARIANT = "distinct"

    CONFIG_KEYS = ("weights",)  # one backend: eager torch (below)
    CONFIG_ENV = {"weights": "WZBENCH_BF_DISTINCT_WEIGHTS"}

    @classmethod
    def weights_path(cls, weights: str | None) -> Path:
        return weights_file(cls.VARIANT, weights)

    def __init__(self, variant: str = "distinct", weights: str | None = None, threads: int = 1, **_):
        self.weights = weights_file(variant, weights)
        self.variant = variant
        torch.set_num_threads(max(1, int(threads)))
        self.model, _ = load_model(self.weights)
        if self.model.cfg.variant != variant:
            raise InputError(str(self.weights), "config", f"a bf-{self.model.cfg.variant} checkpoint, not bf-{variant}")
        self.cfg = self.model.cfg
        # eager torch: an ONNX Runtime export of the tiny models measured within this machine's noise of eager
        # (one thread, under load: integrated 14.0 vs 13.8 ms eager, distinct 13.1 vs 14.3 ms), so BF keeps one
        # backend
        self.backend = "torch"
        self.provenance = weights_provenance(self.weights, self.backend)
        self.controller = BFPPController()
        self.tracker = None
        self.snapped = False  # BF predicts no lane boundaries, so lane snapping never applies

    @torch.no_grad()
    def predict(self, bgra: np.ndarray, raster: np.ndarray | None = None) -> list[dict]:
        rgb = torch.from_numpy(np.ascontiguousarray(bgra[..., 2::-1])).permute(2, 0, 1).float().div_(255.0)
        out = self.model(normalise(rgb)[None])
        return trajectory_entities(decode(out, 0, self.variant))


class BFDistinctAgent(BFAgent):
    """Registry `bf_distinct` (BF-DistinctPlanner)."""

    VARIANT = "distinct"

    def __init__(self, **kw):
        kw.pop("variant", None)
        super().__init__(variant="distinct", **kw)


class BFIntegratedAgent(BFAgent):
    """Registry `bf_integrated` (BF-IntegratedPlanner)."""

    VARIANT = "integrated"
    CONFIG_ENV = {"weights": "WZBENCH_BF_INTEGRATED_WEIGHTS"}

    def __init__(self, **kw):
        kw.pop("variant", None)
        super().__init__(variant="integrated", **kw)
