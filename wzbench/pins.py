"""Machine pins: the same inputs give the same trajectories on any x86-64 machine with AVX2.

NumPy's and llvmpipe's are set by :func:`apply` when ``wzbench`` is first imported (before NumPy is); torch's by
:func:`apply_torch`, which the runner calls before it imports an agent, so closed-loop runs and every worker
they fork or spawn run under all of them while training keeps torch's fastest kernels. Recorded in every run's
provenance (:func:`effective`).

- NumPy: its dispatch is capped at x86-64-v3 (AVX2 + FMA). On AVX-512 machines NumPy otherwise takes its
  AVX-512 kernels for float64 sin / cos / exp / log ..., whose last bits differ from the AVX2 kernels: that
  alone moved 55 of the expert's 228 trajectory hashes between an AVX-512 and an AVX2 machine.
- torch: ATen's kernels capped at AVX2, oneDNN's at AVX2 (agents on the torch backend).
- llvmpipe (camera / LiDAR): 256-bit vectors, the rasteriser in the calling thread.
- Threads (not set here, so training keeps its cores): pool workers run with one OpenMP / MKL / OpenBLAS thread
  (runner.executor) and agents with one torch / ONNX Runtime thread; recorded with the pins.

ONNX Runtime picks its kernels (MLAS) by CPUID and offers no cap: agents on the ONNX backend are the one part
that is not pinned (docs/reproducibility.md says what that costs). A variable the user has set is kept.
"""
from __future__ import annotations

import os
import sys

IMPORT_PINS: dict[str, str] = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "LP_NATIVE_VECTOR_WIDTH": "256",
    "LP_NUM_THREADS": "0",
}
TORCH_PINS: dict[str, str] = {  # about 1.4x slower torch convolutions here than AVX-512 (benchmarks/bench_pins.py)
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
PINS: dict[str, str] = {**IMPORT_PINS, **TORCH_PINS}
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
NUMPY_CAPPED = ("X86_V4", "AVX512_ICL", "AVX512_SPR")  # dispatch targets above AVX2 that the pin turns off


def apply() -> None:
    """Set NumPy's and llvmpipe's pins where the environment does not set them (a no-op for a NumPy already
    imported)."""
    for key, value in IMPORT_PINS.items():
        os.environ.setdefault(key, value)


def apply_torch() -> None:
    """Set torch's pins where the environment does not set them: before torch is imported (or, in a process that
    already imported it, before its first operator: the runner's workers are spawned then, with them set)."""
    for key, value in TORCH_PINS.items():
        os.environ.setdefault(key, value)


def numpy_dispatch() -> list[str] | None:
    """NumPy's dispatch targets the CPU supports and this process uses (None before NumPy is imported)."""
    if "numpy" not in sys.modules:
        return None
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # NumPy 1.x
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    return [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]


def torch_capability() -> str | None:
    """ATen's kernel level in this process ("AVX2", "AVX512", ...; None when torch is not imported)."""
    torch = sys.modules.get("torch")
    if torch is None:
        return None
    try:
        return str(torch.backends.cpu.get_cpu_capability())
    except Exception:  # noqa: BLE001 - an older torch without the query
        return None


def effective() -> dict:
    """What this process runs under: each pinned variable's value, NumPy's active dispatch targets and torch's
    kernel level; `pinned` is False when a variable differs from its pin or NumPy / torch use kernels above the
    cap (imported before wzbench set the pins, or overridden by the user)."""
    dispatch = numpy_dispatch()
    torch_cap = torch_capability()
    env = {k: os.environ.get(k) for k in PINS}
    threads = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    pinned = (env == PINS and not any(t in (dispatch or []) for t in NUMPY_CAPPED)
              and torch_cap in (None, "AVX2", "DEFAULT", "NO AVX"))
    return {"env": env, "threads": threads, "numpy_dispatch": dispatch, "torch_capability": torch_cap,
            "pinned": pinned}
