"""Broad phase: the work per tick does not grow with devices far from every vehicle, and far devices are
never simulated by pymunk."""
import copy

from tests.sim_fixtures import closure_layout
from tests.test_sim_determinism import scripted
from wzbench.scenarios import model as M
from wzbench.sim import compile


def _with_far_cones(n):
    lay = copy.deepcopy(closure_layout(n_traffic=5))
    h, w, ln = M.DEVICE_SIZES["traffic_cone"]
    for k in range(n):  # a field of cones 200 m beside the road
        lay.devices.append(M.Device(200 + k, "traffic_cone", 10.0 + 0.8 * (k % 900), 220.0 + 2.0 * (k // 900),
                                    0.0, ln, w, h, "buffer"))
    return lay


def _count_candidates(world):
    counts = {"n": 0, "space_max": 0}
    for g in (world._grid_dyn, world._grid_fix):
        orig = g.query

        def query(*box, _orig=orig):
            out = _orig(*box)
            counts["n"] += len(out)
            return out

        g.query = query
    return counts


def test_candidates_per_tick_independent_of_far_devices():
    results = []
    for n_far in (0, 780):
        w = compile(_with_far_cones(n_far), seed=0)
        counts = _count_candidates(w)
        for k in range(480):
            w.step(scripted(k))
            counts["space_max"] = max(counts["space_max"], len(w._phys.active))
        results.append((counts["n"], counts["space_max"], w.ego.x, w.ego.y))
    assert results[0] == results[1]
    assert results[0][1] > 0  # devices did enter the pymunk space near the ego


def test_allpairs_examines_everything():
    w = compile(_with_far_cones(700), seed=0, broadphase="allpairs")
    counts = _count_candidates(w)
    w.step(scripted(0))
    assert counts["n"] >= len(w.devices) + len(w.props)
