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

- ONNX Runtime: it picks its kernels (MLAS) by CPUID when it is imported and offers no cap, so
  :func:`apply_onnxruntime` (called by the runner with :func:`apply_torch`, and by each pool worker) imports it
  inside a window where CPUID reports no AVX-512 (wzbench/native/cpuid_cap.c, Linux CPUID faulting); it then
  runs an AVX2 machine's kernels for the life of the process. ``WZBENCH_ONNXRUNTIME_ISA=native`` opts out.

A variable the user has set is kept. docs/reproducibility.md measures what each pin costs.
"""
from __future__ import annotations

import ctypes
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

from wzbench.filecache import cache_dir, file_sha256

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
ORT_ISA_ENV = "WZBENCH_ONNXRUNTIME_ISA"
ORT_ISA_CHOICES = ("avx2", "native")  # the default first
CPUID_CAP_SOURCE = Path(__file__).resolve().parent / "native" / "cpuid_cap.c"
_ONNXRUNTIME: dict = {}  # what apply_onnxruntime found, for effective()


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


def cpu_flags() -> set[str]:
    """The CPU's feature flags as the kernel reports them (/proc/cpuinfo; empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    line = next((ln for ln in text.splitlines() if ln.startswith("flags")), "")
    return set(line.partition(":")[2].split())


def cpuid_cap_library() -> Path:
    """The CPUID cap (wzbench/native/cpuid_cap.c) built with the system C compiler into the cache, once per source
    version ($WZBENCH_CACHE/native/, written atomically); OSError when it cannot be built."""
    cache = cache_dir("native")
    lib = cache / f"cpuid_cap-{file_sha256(CPUID_CAP_SOURCE)[:16]}.so"
    if lib.exists():
        return lib
    cache.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=cache, suffix=".so.tmp")
    os.close(fd)
    try:
        cc = os.environ.get("CC") or "cc"
        res = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", tmp, str(CPUID_CAP_SOURCE)],
                             capture_output=True, text=True)
        if res.returncode != 0:
            raise OSError(f"{cc} could not build {CPUID_CAP_SOURCE.name}: {res.stderr.strip()[:200]}")
        os.replace(tmp, lib)
    except FileNotFoundError as exc:
        raise OSError(f"no C compiler to build {CPUID_CAP_SOURCE.name} ({exc.filename})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


def onnxruntime_isa() -> str:
    """The kernels ``$WZBENCH_ONNXRUNTIME_ISA`` asks for: one of ORT_ISA_CHOICES (unset or empty: the first).
    ValueError naming the allowed values for anything else."""
    mode = os.environ.get(ORT_ISA_ENV, "").strip().lower() or ORT_ISA_CHOICES[0]
    if mode not in ORT_ISA_CHOICES:
        raise ValueError(f"{ORT_ISA_ENV}={os.environ[ORT_ISA_ENV]!r} is not one of {', '.join(ORT_ISA_CHOICES)}")
    return mode


def apply_onnxruntime() -> dict:
    """Import ONNX Runtime with its kernels capped at AVX2 (once per process; a no-op after the first call).

    Pinned when the CPU has no AVX-512 (its kernels are AVX2's already) or when CPUID reported no AVX-512 while
    ONNX Runtime was imported. Not pinned, with the reason: ONNX Runtime imported before (its kernels are
    chosen), no CPUID faulting, no C compiler, ``WZBENCH_ONNXRUNTIME_ISA=native``, or no AVX2."""
    if _ONNXRUNTIME:
        return dict(_ONNXRUNTIME)
    try:
        mode, bad_value = onnxruntime_isa(), ""
    except ValueError as exc:
        mode, bad_value = os.environ[ORT_ISA_ENV], str(exc)
    flags = cpu_flags()
    state = {"isa": mode, "pinned": False, "reason": bad_value}
    if bad_value:
        pass  # not pinned; the reason says why
    elif "onnxruntime" in sys.modules:
        state["reason"] = "imported before the pin: its kernels were chosen then"
    elif mode == "native":
        state["reason"] = f"{ORT_ISA_ENV}=native: the CPU's own kernels"
    elif platform.machine() != "x86_64" or "avx2" not in flags:
        state["reason"] = "not an x86-64 CPU with AVX2"
    elif "avx512f" not in flags:
        state.update(pinned=True, reason="no AVX-512 on this CPU: its kernels are AVX2's")
    else:
        state.update(_import_capped())
    _ONNXRUNTIME.update(state)
    return dict(state)


def _import_capped() -> dict:
    try:
        lib = ctypes.CDLL(str(cpuid_cap_library()))
    except OSError as exc:
        return {"reason": str(exc)}
    lib.wz_cpuid_cap_end.restype = ctypes.c_ulong
    if lib.wz_cpuid_cap_begin() != 0:
        return {"reason": "no CPUID faulting on this kernel or CPU (arch_prctl ARCH_SET_CPUID)"}
    try:
        import onnxruntime  # noqa: F401  (MLAS reads CPUID here, once)
    except ImportError:
        return {"reason": "onnxruntime is not installed"}
    finally:
        emulated = lib.wz_cpuid_cap_end()
    if not emulated:
        return {"reason": "ONNX Runtime read no CPUID while it was imported"}
    return {"pinned": True, "reason": f"imported with AVX-512 hidden from CPUID ({emulated} CPUID reads)"}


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
    """What this process runs under: each pinned variable's value, NumPy's active dispatch targets, torch's
    kernel level and ONNX Runtime's pin (None before :func:`apply_onnxruntime`); `pinned` is False when a
    variable differs from its pin, NumPy / torch use kernels above the cap (imported before wzbench set the
    pins, or overridden by the user) or ONNX Runtime's pin did not take."""
    dispatch = numpy_dispatch()
    torch_cap = torch_capability()
    env = {k: os.environ.get(k) for k in PINS}
    threads = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    ort = dict(_ONNXRUNTIME) or None
    pinned = (env == PINS and not any(t in (dispatch or []) for t in NUMPY_CAPPED)
              and torch_cap in (None, "AVX2", "DEFAULT", "NO AVX") and (ort is None or ort["pinned"]))
    return {"env": env, "threads": threads, "numpy_dispatch": dispatch, "torch_capability": torch_cap,
            "onnxruntime": ort, "pinned": pinned}


def single_threaded_torch() -> None:
    """One route = one core: limit torch's intra-op threads if the agent brought torch in (torch is optional)."""
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)
