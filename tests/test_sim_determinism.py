"""Determinism: identical state hashes for identical inputs (in-process, across processes, and with the
spatial-grid broad phase vs the all-pairs one)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from tests.sim_fixtures import closure_layout
from wzbench.control import Control
from wzbench.sim import compile

ROOT = Path(__file__).resolve().parents[1]


def scripted(tick: int) -> Control:
    """Drive in the closed lane into the taper, swerve left and right through the cones."""
    steer = 0.0
    if 300 <= tick < 420:
        steer = 0.04 * np.sin(tick / 9.0)
    return Control(throttle=0.6 if tick < 250 else 0.25, steer=float(steer), brake=0.0)


def run(seed=0, ticks=480, broadphase="grid", every=40):
    w = compile(closure_layout(n_traffic=5), seed=seed, broadphase=broadphase)
    hashes, n_events = [], 0
    for k in range(ticks):
        n_events += len(w.step(scripted(k)))
        if k % every == every - 1:
            hashes.append(w.state_hash())
    return w, hashes, n_events


def test_same_seed_same_hashes_and_seed_matters():
    w1, h1, _ = run(seed=3, ticks=200)
    w2, h2, _ = run(seed=3, ticks=200)
    _, h3, _ = run(seed=4, ticks=200)
    assert h1 == h2
    assert h1[-1] != h3[-1]  # the seed draws the traffic's desired speeds and headways


def test_grid_and_allpairs_give_bit_identical_trajectories():
    wg, hg, ng = run(broadphase="grid")
    wa, ha, na = run(broadphase="allpairs")
    assert hg == ha and ng == na
    moved = np.hypot(*(wg.devices.xy - np.array([[d.x, d.y] for d in wg.layout.devices])).T) > 0.05
    assert moved.sum() >= 3  # the run really pushed devices around, so the comparison covers contacts
    assert wg.devices.knocked.any()


def test_same_hash_across_processes():
    _, h, _ = run(ticks=160)
    code = ("import json; from tests.test_sim_determinism import run; "
            "print(json.dumps(run(ticks=160)[1]))")
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                         check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == h


def test_hash_changes_with_state():
    w = compile(closure_layout(n_traffic=0), seed=0)
    h0 = w.state_hash()
    w.step(Control())
    h1 = w.state_hash()
    assert h0 != h1  # the tick counter is part of the state
    w2 = compile(closure_layout(n_traffic=0), seed=0)
    w2.step(Control(throttle=0.1))
    assert w2.state_hash() != h1
