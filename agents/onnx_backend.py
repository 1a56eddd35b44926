"""ONNX Runtime inference for the shipped torch models (about 1.8x faster than eager torch on one CPU thread).

A model is exported once per (weights file sha256, model source, input shapes, torch version) into the cache
(`$WZBENCH_CACHE/onnx/`, wzbench.filecache; written atomically, so parallel workers may race safely) and run
with one intra-op thread. Sessions are kept per process, so a worker builds each session once for all its
routes.

Backends: `torch` (eager), `onnx` (ONNX Runtime; an error if it cannot be used), `auto` (ONNX Runtime when
`onnxruntime` and `onnx` import and the export succeeds, else eager torch with one warning line), `onnx_int8`
(a committed int8 graph made by `wzbench-train quantize`, agents/bfpp/quantize.py; agents that have one).
Choose with the agent's `backend=` argument or the `WZBENCH_BACKEND` environment variable; the default is `auto`.
Every backend is deterministic; torch and onnx differ by float rounding (about 1e-4) and int8 by quantization,
so closed-loop runs are bit-reproducible per backend, not across backends.
"""
from __future__ import annotations

import hashlib
import inspect
import os
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from wzbench.errors import InputError
from wzbench.filecache import cache_dir, file_sha256

BACKENDS = ("auto", "onnx", "onnx_int8", "torch")
OPSET = 17
_SESSIONS: dict[str, object] = {}


def weights_provenance(weights: Path, backend: str, **extra) -> dict:
    """An agent's `provenance` (wzbench.agent.provenance_of): weights file name, its sha256, the backend."""
    return {"weights": Path(weights).name, "weights_sha256": file_sha256(weights), "backend": backend, **extra}


def resolve_backend(backend: str | None) -> str:
    name = (backend or os.environ.get("WZBENCH_BACKEND") or "auto").strip().lower()
    if name not in BACKENDS:
        raise InputError("agent backend", "backend / WZBENCH_BACKEND", f"{name!r} is not one of {', '.join(BACKENDS)}")
    return name


class OutputTuple(torch.nn.Module):
    """`model(*inputs)` returns a dict; the exported graph returns the entries named in `names`, in that order."""

    def __init__(self, model: torch.nn.Module, names: Sequence[str]):
        super().__init__()
        self.model = model
        self.names = tuple(names)

    def forward(self, *inputs):
        out = self.model(*inputs)
        return tuple(out[k] for k in self.names)


class OnnxModel:
    """A torch module's forward as an ONNX Runtime session: `model(*arrays) -> list of arrays` (inputs in the
    dtypes of the export example)."""

    def __init__(self, path: Path, input_names: Sequence[str]):
        key = str(path)
        if key not in _SESSIONS:
            import onnxruntime as ort

            so = ort.SessionOptions()
            so.intra_op_num_threads = 1
            so.inter_op_num_threads = 1
            so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
            _SESSIONS[key] = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        self.session = _SESSIONS[key]
        self.input_names = list(input_names)
        self.path = path

    def __call__(self, *arrays: np.ndarray) -> list[np.ndarray]:
        feed = {n: np.ascontiguousarray(a) for n, a in zip(self.input_names, arrays)}  # dtypes as exported
        return self.session.run(None, feed)


def export(module: torch.nn.Module, example: tuple[torch.Tensor, ...], input_names: Sequence[str],
           output_names: Sequence[str], path: Path) -> Path:
    """Export `module` (eval mode, fixed shapes) to `path` atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".onnx.tmp")
    os.close(fd)
    try:
        # grad mode on: under no_grad, eval-mode attention takes a fused fast path that has no ONNX export
        with warnings.catch_warnings(), torch.enable_grad():
            warnings.simplefilter("ignore")
            torch.onnx.export(module.eval(), example, tmp, input_names=list(input_names),
                              output_names=list(output_names), opset_version=OPSET, dynamo=False)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def source_sha256(model: torch.nn.Module) -> str:
    """sha256 over the source files of every module class in `model`: an edit to the model code (same weights,
    new graph) gets a new export instead of a stale cached one."""
    files = sorted({inspect.getsourcefile(type(m)) or "" for m in model.modules()} - {""})
    return hashlib.sha256("".join(file_sha256(f) for f in files).encode()).hexdigest()


def onnx_model(backend: str | None, weights: str | Path, model: torch.nn.Module,
               example: tuple[torch.Tensor, ...], input_names: Sequence[str],
               output_names: Sequence[str], int8: Path | None = None) -> OnnxModel | None:
    """The ONNX Runtime model for `weights` under `backend`, or None for eager torch.

    `model(*example)` returns a dict; its `output_names` entries become the graph's outputs (exported only when
    the cache has no export yet). `onnx_int8` runs the graph file `int8` (already checked by the caller)."""
    name = resolve_backend(backend)
    if name == "torch":
        return None
    if name == "onnx_int8":
        if int8 is None:
            raise InputError(str(weights), "backend", "this agent has no int8 model (allowed: auto, onnx, torch)")
        return OnnxModel(Path(int8), input_names)
    try:
        import onnx  # noqa: F401  (the exporter needs it)
        import onnxruntime  # noqa: F401

        shapes = "_".join("x".join(str(s) for s in t.shape) for t in example)
        stem = Path(weights).stem
        path = cache_dir("onnx") / (f"{stem}-{file_sha256(weights)[:16]}-{source_sha256(model)[:8]}-{shapes}"
                                    f"-torch{torch.__version__}.onnx")
        if not path.exists():
            export(OutputTuple(model, output_names), example, input_names, output_names, path)
        return OnnxModel(path, input_names)
    except Exception as exc:
        if name == "onnx":
            raise InputError(str(weights), "backend", f"ONNX Runtime unavailable: {type(exc).__name__}: {exc}")
        print(f"wzbench: ONNX Runtime unavailable ({type(exc).__name__}: {exc}); using eager torch", file=sys.stderr)
        return None
