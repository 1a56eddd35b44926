"""Machine pins are set before NumPy loads, seen by workers, and recorded; an override is recorded as unpinned."""
import json
import os
import subprocess
import sys
from pathlib import Path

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
