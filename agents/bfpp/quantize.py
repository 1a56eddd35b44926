"""int8 BF++ for ONNX Runtime (`backend: onnx_int8`): static post-training quantization of the matrix products.

The fp32 graph (the one `backend: onnx` runs, agents/onnx_backend.py) is quantized in QDQ form by ONNX Runtime's
quantizer: the matrix products of the ConvNeXt trunk (its pointwise layers, most of the model's multiply-adds) get
per-output-channel symmetric int8 weights and uint8 activations whose ranges are calibrated (MinMax) on WAVE
*training* frames. The decoder, the heads and the refiners stay fp32: quantizing them too moved the predicted
curves by a median 0.36 m against fp32 on val frames, the trunk alone by 0.01 m. Convolutions, normalisation,
GELU and grid sampling stay fp32 (quantizing the convolutions measured slower here). Weights use
7 bits (`reduce_range`): a uint8 x int7 pair sum cannot saturate the 16-bit lanes of AVX2's VPMADDUBSW, so the
integer accumulations are exact on AVX2, AVX-512 and VNNI machines alike.

    wzbench-train quantize --weights agents/weights/bfpp_cam_tiny.pt --data data/wave72f_calib \\
        --out agents/weights/bfpp_cam_tiny_int8.onnx

The file records the sha256 of the weights it was made from (`source_weights_sha256`, with the calibration
folder and frame count) in its metadata; the agent refuses an int8 file made from other weights.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import torch

from agents.bfpp.decode import DECODED_OUTPUTS
from agents.onnx_backend import OutputTuple, export, resolve_backend
from wzbench.errors import InputError
from wzbench.filecache import file_sha256, per_file_version

QUANTIZED_OPS = ("MatMul", "Gemm")
QUANTIZED_SCOPE = "/model/trunk/"  # node-name prefix of the quantized products (torch's ONNX export scopes)
SOURCE_KEY = "source_weights_sha256"


def graph_inputs(cfg) -> tuple[tuple[str, ...], tuple[torch.Tensor, ...]]:
    """The BF++ graph's input names and zero example tensors: the image, and the LiDAR raster for camera+LiDAR
    (the closed-loop agent, `predict --backend` and the quantizer export the same graph)."""
    names = ("image", "lidar") if cfg.use_lidar else ("image",)
    return names, tuple(torch.zeros(1, 3, cfg.image_height, cfg.image_width) for _ in names)


def calibration_feeds(data: str | Path, limit: int, cfg) -> list[dict[str, np.ndarray]]:
    """`limit` evenly spread training frames as ONNX feeds (normalised image, LiDAR raster for camera+LiDAR)."""
    from agents.bfpp.train import spread_dataset
    from agents.training import normalise

    try:
        ds = spread_dataset(data, "train", limit, cfg)
    except FileNotFoundError as exc:
        raise InputError(str(data), "<folder>", f"not a WAVE dataset ({exc})") from None
    if len(ds) == 0:
        raise InputError(str(data), "train split", "no training frames to calibrate on")
    feeds = []
    for i in range(len(ds)):
        item = ds[i]
        feed = {"image": normalise(item["image"][None]).numpy()}
        if cfg.use_lidar:
            feed["lidar"] = item["raster"][None].numpy().astype(np.float32)
        feeds.append(feed)
    return feeds


def quantize(weights: str | Path, data: str | Path, out: str | Path, limit: int = 256) -> dict:
    """Write the int8 graph of `weights` to `out` (atomically); returns its metadata."""
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

    from agents.bfpp.train import load_model

    model, _ = load_model(weights)
    cfg = model.cfg
    names, example = graph_inputs(cfg)
    feeds = calibration_feeds(data, limit, cfg)

    class Frames(CalibrationDataReader):
        def __init__(self):
            self.it = iter(feeds)

        def get_next(self):
            return next(self.it, None)

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {SOURCE_KEY: file_sha256(weights), "source_weights": Path(weights).name,
            "calibration_data": Path(data).name, "calibration_frames": str(len(feeds)),
            "quantized_ops": ",".join(QUANTIZED_OPS), "quantized_scope": QUANTIZED_SCOPE, "torch": torch.__version__}
    with tempfile.TemporaryDirectory() as tmp:
        fp32 = export(OutputTuple(model, DECODED_OUTPUTS), example, names, DECODED_OUTPUTS, Path(tmp) / "fp32.onnx")
        import onnx

        nodes = [n.name for n in onnx.load(str(fp32)).graph.node
                 if n.op_type in QUANTIZED_OPS and n.name.startswith(QUANTIZED_SCOPE)]
        if not nodes:
            raise RuntimeError(f"no {'/'.join(QUANTIZED_OPS)} node under {QUANTIZED_SCOPE} in the exported graph")
        q = Path(tmp) / "int8.onnx"
        quantize_static(str(fp32), str(q), Frames(), quant_format=QuantFormat.QDQ, per_channel=True,
                        reduce_range=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                        op_types_to_quantize=list(QUANTIZED_OPS), nodes_to_quantize=nodes)
        graph = onnx.load(str(q))
        del graph.metadata_props[:]
        for k, v in meta.items():
            graph.metadata_props.add(key=k, value=v)
        fd, part = tempfile.mkstemp(dir=out.parent, suffix=".onnx.tmp")
        os.close(fd)
        try:
            onnx.save(graph, part)
            os.chmod(part, 0o644)
            os.replace(part, out)
        finally:
            if os.path.exists(part):
                os.unlink(part)
    return meta


@per_file_version
def _metadata_props(path: Path) -> dict[str, str]:
    import onnx

    graph = onnx.load(str(path), load_external_data=False)
    return {p.key: p.value for p in graph.metadata_props}


def source_of(path: str | Path) -> dict[str, str]:
    """The metadata an int8 file carries (empty for other ONNX files); read once per process for each version of
    the file, since the check runs before the run and again for each route's agent."""
    return dict(_metadata_props(path))


def check_int8_file(path: str | Path, weights: str | Path) -> Path:
    """`path` when it exists and was made from `weights`; else InputError naming the file."""
    path = Path(path)
    if not path.exists():
        raise InputError(str(path), "<file>", "int8 model not found (make it with `wzbench-train quantize`)")
    made_from = source_of(path).get(SOURCE_KEY)
    if made_from != file_sha256(weights):
        raise InputError(str(path), SOURCE_KEY, f"made from other weights than {Path(weights).name} "
                                                f"({(made_from or 'none')[:16]}); re-run `wzbench-train quantize`")
    return path


def int8_file(weights: Path) -> Path:
    """The int8 graph of a weights file: `<stem>_int8.onnx` beside it."""
    return Path(weights).with_name(f"{Path(weights).stem}_int8.onnx")


def checked_int8(weights: Path, backend: str | None) -> Path | None:
    """The int8 file (checked to be made from `weights`) when the backend is onnx_int8, else None."""
    if resolve_backend(backend) != "onnx_int8":
        return None
    return check_int8_file(int8_file(weights), weights)


def add_quantize_parser(subparsers) -> None:
    p = subparsers.add_parser("quantize", help="int8 ONNX model of BF++ weights, calibrated on WAVE training frames")
    p.add_argument("--weights", required=True, help="checkpoint or shipped weights file")
    p.add_argument("--data", required=True, help="dataset folder written by `wzbench wave generate` (train split)")
    p.add_argument("--out", required=True, help="the .onnx file to write")
    p.add_argument("--limit", type=int, default=256, help="calibration frames, evenly spread (default 256)")

    def run(a) -> int:
        import logging

        if a.limit < 1:
            raise InputError("--limit", str(a.limit), "must be >= 1")
        logging.getLogger().setLevel(logging.ERROR)  # the quantizer's advice on pre-processing, per call
        meta = quantize(a.weights, a.data, a.out, a.limit)
        print(f"wrote {a.out}: " + json.dumps(meta))
        return 0

    p.set_defaults(func=run)
