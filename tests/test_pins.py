"""Machine pins are set before NumPy loads, seen by workers, and recorded; an override is recorded as unpinned."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wzbench import pins

ROOT = Path(__file__).resolve().parents[1]
PROBE = ("import wzbench, json, numpy; from wzbench import pins; pins.apply_torch(); import torch; "
         "print(json.dumps(pins.effective()))")


def probe(env_over: dict) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in pins.PINS}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env={**env, **env_over}, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)


def test_this_process_runs_pinned():
    eff = pins.effective()
    assert eff["pinned"] is True and eff["env"] == pins.PINS
    assert not set(eff["numpy_dispatch"]) & set(pins.NUMPY_CAPPED)
    assert eff["torch_capability"] in ("AVX2", "DEFAULT", "NO AVX")


def test_a_fresh_process_is_pinned_by_importing_wzbench():
    eff = probe({})
    assert eff["pinned"] is True and eff["env"] == pins.PINS


def test_a_user_override_is_kept_and_recorded_as_unpinned():
    eff = probe({"NPY_DISABLE_CPU_FEATURES": ""})
    assert eff["env"]["NPY_DISABLE_CPU_FEATURES"] == "" and eff["pinned"] is False


# a small graph whose ONNX Runtime kernels (NCHWc convolution, erf, matrix product, softmax) give other last bits
# with AVX-512 than with AVX2
ORT_PROBE = """
import hashlib, json, numpy as np
from wzbench import pins
state = pins.apply_onnxruntime()
from onnx import TensorProto, helper, numpy_helper
import onnxruntime as ort
rng = np.random.default_rng(0)
init = [numpy_helper.from_array(rng.standard_normal((32, 16, 3, 3)).astype(np.float32), "W"),
        numpy_helper.from_array(rng.standard_normal((2048, 64)).astype(np.float32) * 0.05, "M"),
        numpy_helper.from_array(np.array([1, 2048], np.int64), "shape")]
nodes = [helper.make_node("Conv", ["x", "W"], ["c"], pads=[1, 1, 1, 1]), helper.make_node("Erf", ["c"], ["e"]),
         helper.make_node("Reshape", ["e", "shape"], ["r"]), helper.make_node("MatMul", ["r", "M"], ["m"]),
         helper.make_node("Softmax", ["m"], ["y"], axis=-1)]
graph = helper.make_graph(nodes, "probe", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 16, 8, 8])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 64])], init)
model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
model.ir_version = 8
so = ort.SessionOptions()
so.intra_op_num_threads = 1
y = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"]).run(
    None, {"x": rng.standard_normal((1, 16, 8, 8)).astype(np.float32)})[0]
print(json.dumps({**state, "hash": hashlib.sha256(y.tobytes()).hexdigest()}))
"""


def ort_probe(env_over: dict, first: str = "") -> dict:
    env = {k: v for k, v in os.environ.items() if k not in (pins.ORT_ISA_ENV, "LD_PRELOAD")}
    out = subprocess.run([sys.executable, "-c", first + ORT_PROBE], cwd=ROOT, env={**env, **env_over},
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def test_onnxruntime_runs_an_avx2_machines_kernels():
    capped, native = ort_probe({}), ort_probe({pins.ORT_ISA_ENV: "native"})
    assert native["pinned"] is False and "native" in native["reason"]
    flags = pins.cpu_flags()
    if "avx512f" not in flags:  # its own kernels are AVX2's
        assert capped["pinned"] is True and capped["hash"] == native["hash"]
        return
    if "cpuid_fault" not in flags:
        assert capped["pinned"] is False and "CPUID faulting" in capped["reason"]
        return
    # the whole process (and NumPy, torch, llvmpipe) as on an AVX2-only machine: benchmarks/as_avx2.py
    avx2 = ort_probe({pins.ORT_ISA_ENV: "native", "LD_PRELOAD": str(pins.cpuid_cap_library()),
                      "WZBENCH_CPUID_CAP_AT_LOAD": "1"})
    assert capped["pinned"] is True and "CPUID reads" in capped["reason"]
    assert capped["hash"] == avx2["hash"] != native["hash"]


def test_onnxruntime_imported_before_the_pin_is_recorded_unpinned():
    state = ort_probe({}, first="import onnxruntime\n")
    assert state["pinned"] is False and "imported before" in state["reason"]


def test_an_unknown_onnxruntime_isa_is_one_line_and_exit_2(tmp_path):
    env = {**os.environ, pins.ORT_ISA_ENV: "avx512"}
    res = subprocess.run([sys.executable, "-m", "wzbench", "run", "--agent", "expert", "--route-ids", "0",
                          "--out", str(tmp_path / "run")], cwd=ROOT, env=env, capture_output=True, text=True)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert pins.ORT_ISA_ENV in res.stderr and "avx2, native" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "run" / "results.json").exists()


def test_the_onnxruntime_isa_variable_is_read_in_one_place(monkeypatch):
    """run (which refuses a bad value) and apply_onnxruntime (which records it) both read it via onnxruntime_isa."""
    for raw, want in ((None, "avx2"), ("", "avx2"), ("  ", "avx2"), ("Native", "native"), ("avx2", "avx2")):
        if raw is None:
            monkeypatch.delenv(pins.ORT_ISA_ENV, raising=False)
        else:
            monkeypatch.setenv(pins.ORT_ISA_ENV, raw)
        assert pins.onnxruntime_isa() == want
    monkeypatch.setenv(pins.ORT_ISA_ENV, "avx512")
    with pytest.raises(ValueError, match="'avx512' is not one of avx2, native"):
        pins.onnxruntime_isa()
