"""BF++ int8 path (`backend: onnx_int8`, agents/bfpp/quantize.py): the shipped graph is the shipped weights',
deterministic, close to fp32 and not equal to it; a graph from other weights is refused; `wzbench-train
quantize` calibrates on the training split of a WAVE folder; `wave generate --splits` plans only those splits."""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from agents.bfpp.agent import DEFAULT_WEIGHTS, BFPPCameraAgent
from agents.bfpp.quantize import SOURCE_KEY, check_int8_file, int8_file, quantize, source_of
from wzbench.filecache import file_sha256
from wzbench.errors import InputError
from wzbench.wave.generate import GenConfig, build_plan, generate


@pytest.fixture(autouse=True, scope="module")
def private_cache(tmp_path_factory):
    """One export cache for the module (each fp32 export takes seconds), never the user's."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("WZBENCH_CACHE", str(tmp_path_factory.mktemp("cache")))
        mp.delenv("WZBENCH_BACKEND", raising=False)
        yield


@pytest.fixture(scope="module")
def wave(tmp_path_factory):
    """Three rendered WAVE training frames (camera + LiDAR raster)."""
    data = tmp_path_factory.mktemp("wave")
    generate(GenConfig(towns=("town01",), layouts_per_town=2, replays=1, splits=("train",)), data, limit=3,
             workers=1, progress=False)
    return data


def test_shipped_int8_graph_is_made_from_the_shipped_weights():
    weights = DEFAULT_WEIGHTS["camera"]
    meta = source_of(int8_file(weights))
    assert meta[SOURCE_KEY] == file_sha256(weights)
    assert int(meta["calibration_frames"]) > 0 and meta["quantized_ops"] == "MatMul,Gemm"


def test_int8_is_deterministic_close_to_fp32_and_recorded(wave, one_torch_thread):
    from agents.bfpp.quantize import calibration_feeds

    int8, fp32 = BFPPCameraAgent(backend="onnx_int8"), BFPPCameraAgent(backend="onnx")
    assert int8.backend == "onnx_int8" and int8.provenance["int8_sha256"] == file_sha256(int8_file(int8.weights))
    again = BFPPCameraAgent(backend="onnx_int8")
    real = np.asarray(int8.model.real_curves)
    for feed in calibration_feeds(wave, 3, int8.cfg):
        a, b, c = int8.onnx(feed["image"]), fp32.onnx(feed["image"]), again.onnx(feed["image"])
        for x, z in zip(a, c):
            assert np.array_equal(x, z)  # same graph, same input: same bits
        y8, y32 = (y.reshape(-1, y.shape[-1])[real] for y in (a[0], b[0]))  # the curves that exist
        assert not np.array_equal(y8, y32)  # a different path
        assert np.median(np.abs(y8 - y32)) < 0.1  # metres
        o8, o32 = a[2].reshape(-1)[real], b[2].reshape(-1)[real]  # objectness logits
        assert np.corrcoef(o8, o32)[0, 1] > 0.95


def test_int8_from_other_weights_is_refused(tmp_path):
    weights = tmp_path / "mine.pt"
    shutil.copy(DEFAULT_WEIGHTS["camera_lidar"], weights)
    shutil.copy(int8_file(DEFAULT_WEIGHTS["camera"]), int8_file(weights))
    with pytest.raises(InputError, match=SOURCE_KEY):
        check_int8_file(int8_file(weights), weights)
    with pytest.raises(InputError, match="int8 model not found"):
        check_int8_file(tmp_path / "none_int8.onnx", weights)


def test_generate_splits_plans_only_those_layouts(tmp_path):
    base = GenConfig(towns=("town01",), layouts_per_town=10, replays=1, sensors=False)
    every = build_plan(base)
    val = build_plan(GenConfig(towns=("town01",), layouts_per_town=10, replays=1, sensors=False, splits=("val",)))
    assert val and {s.split for s in val} == {"val"}
    assert val == [s for s in every if s.split == "val"]  # the same sequences, seeds and lengths


def test_quantize_calibrates_on_training_frames(wave, tmp_path, one_torch_thread):
    out = tmp_path / "w_int8.onnx"
    meta = quantize(DEFAULT_WEIGHTS["camera"], wave, out, limit=3)
    assert out.exists() and source_of(out) == meta and meta["calibration_frames"] == "3"
    with pytest.raises(InputError, match="annotations"):
        quantize(DEFAULT_WEIGHTS["camera"], tmp_path / "nothing", out, limit=3)
