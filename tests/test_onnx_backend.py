"""ONNX Runtime backend: same outputs as eager torch (float rounding only), cached export, clear errors."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.bfpp.agent import BFPPCameraAgent, BFPPCameraLidarAgent
from agents.onnx_backend import resolve_backend
from agents.tfpp.agent import TFPPAgent
from wzbench.errors import InputError


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WZBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("WZBENCH_BACKEND", raising=False)


def _inputs(agent, seed=0):
    rng = np.random.default_rng(seed)
    h, w = agent.cfg.image_height, agent.cfg.image_width
    bgra = rng.integers(0, 256, (h, w, 4), dtype=np.uint8)
    raster = rng.random((h, w, 3), dtype=np.float32) if agent.cfg.use_lidar else None
    return bgra, raster


@pytest.mark.parametrize("cls", [BFPPCameraAgent, BFPPCameraLidarAgent])
def test_onnx_matches_torch(cls, one_torch_thread, tmp_path):
    fast, ref = cls(backend="onnx"), cls(backend="torch")
    assert fast.backend == "onnx" and ref.backend == "torch"
    assert list((tmp_path / "cache" / "onnx").glob("*.onnx"))
    for seed in range(2):
        a, b = fast.predict(*_inputs(fast, seed)), ref.predict(*_inputs(ref, seed))
        assert [(e["type"], e["query"], e["option"]) for e in a] == [(e["type"], e["query"], e["option"]) for e in b]
        for ea, eb in zip(a, b):
            assert np.abs(np.asarray(ea["y"]) - np.asarray(eb["y"])).max() < 1e-3
            assert abs(ea["score"] - eb["score"]) < 1e-3


def test_tfpp_onnx_matches_torch(one_torch_thread):
    fast, ref = TFPPAgent(backend="onnx"), TFPPAgent(backend="torch")
    rng = np.random.default_rng(0)
    bgra = rng.integers(0, 256, (fast.cfg.image_height, fast.cfg.image_width, 4), dtype=np.uint8)
    pts = np.column_stack([rng.uniform(-30, 30, (3000, 2)), rng.uniform(-1.5, 1.0, 3000),
                           rng.random(3000)]).astype(np.float32)
    for command in (0, 1, 2):
        a, b = fast.predict(bgra, pts, command), ref.predict(bgra, pts, command)
        assert np.abs(a["path"] - b["path"]).max() < 1e-3 and abs(a["speed"] - b["speed"]) < 1e-3


def test_backend_names_are_checked(monkeypatch):
    assert resolve_backend("TORCH") == "torch"
    monkeypatch.setenv("WZBENCH_BACKEND", "tensorrt")
    with pytest.raises(InputError, match="not one of auto, onnx, onnx_int8, torch"):
        resolve_backend(None)


def test_auto_falls_back_to_torch_when_onnxruntime_is_missing(monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    agent = BFPPCameraAgent()
    assert agent.backend == "torch" and "using eager torch" in capsys.readouterr().err
    with pytest.raises(InputError, match="ONNX Runtime unavailable"):
        BFPPCameraAgent(backend="onnx")


def test_export_cache_key_follows_the_model_source():
    """Same weights, edited model code: a new export, never the stale cached graph."""
    from agents.onnx_backend import source_sha256

    class Edited(torch.nn.Linear):  # defined in this file: its source is this test module
        pass

    plain = source_sha256(torch.nn.Sequential(torch.nn.Linear(2, 2)))
    assert plain == source_sha256(torch.nn.Sequential(torch.nn.Linear(3, 3)))  # weights / sizes do not matter
    assert source_sha256(torch.nn.Sequential(Edited(2, 2))) != plain
