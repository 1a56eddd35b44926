"""World compilation: road network from layout lanes, bad input, control faults, rendering."""
import copy
import glob
import math
from pathlib import Path

import numpy as np
import pytest

from tests.sim_fixtures import closure_layout, curved_layout
from wzbench.control import Control
from wzbench.errors import AgentFault, InputError
from wzbench.scenarios.layout_io import save_layout
from wzbench.sim import compile

ROOT = Path(__file__).resolve().parents[1]
CATALOGUE = sorted(glob.glob(str(ROOT / "scenarios" / "layouts" / "*.json")))


def _lane_error(world, lane):
    hw = world.network.get_lane(world.lane_index[lane.lane_id])
    pts = np.asarray(lane.centre)
    errs = []
    for p in pts[:: max(1, len(pts) // 20)]:
        lon, lat = hw.local_coordinates(p)
        errs.append(abs(lat))
    return max(errs), hw


def test_network_lanes_follow_the_layout_centres():
    w = compile(curved_layout(), seed=0)
    kinds = {}
    for lane in w.layout.road.lanes:
        err, hw = _lane_error(w, lane)
        kinds[lane.geometry["kind"]] = type(hw).__name__
        assert err < 0.05, (lane.lane_id, err)
        assert hw.width_at(0.0) == lane.width and hw.speed_limit == lane.speed_limit
    assert kinds == {"circular": "CircularLane", "poly": "PolyLaneFixedWidth"}
    # adjacent lanes of the same stretch share an edge, left to right
    a1, a2 = w.lane_index["A1"], w.lane_index["A2"]
    assert a1[:2] == a2[:2] and (a1[2], a2[2]) == (0, 1)


def test_closed_lane_is_forbidden_and_straight():
    w = compile(closure_layout(), seed=0)
    hw = w.network.get_lane(w.lane_index["L3"])
    assert type(hw).__name__ == "StraightLane" and hw.forbidden
    assert not w.network.get_lane(w.lane_index["L2"]).forbidden
    assert len(w.devices) >= 150 and set(w.devices.types) >= {"traffic_cone", "jersey_barrier"}


@pytest.mark.skipif(not CATALOGUE, reason="no generated catalogue")
def test_catalogue_layouts_compile():
    for f in CATALOGUE[::7]:
        w = compile(f, seed=0)
        for lane in w.layout.road.lanes[:3]:
            assert _lane_error(w, lane)[0] < 0.2, (f, lane.lane_id)


def test_invalid_layouts_raise_one_line_input_errors(tmp_path):
    lay = copy.deepcopy(closure_layout())
    lay.traffic[0].path = "corridor:nope"
    with pytest.raises(InputError, match=r"traffic\[0\]\.path: unknown path 'corridor:nope'"):
        compile(lay, seed=0)
    lay = copy.deepcopy(closure_layout())
    lay.devices[3].type = "pylon"
    with pytest.raises(InputError, match=r"devices\[3\]\.type"):
        compile(lay, seed=0)
    path = tmp_path / "bad.json"
    save_layout(closure_layout(), path)
    path.write_text(path.read_text().replace('"traffic_cone"', '"pylon"', 1))
    with pytest.raises(InputError) as exc:
        compile(path, seed=0)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_bad_controls_are_rejected_before_touching_the_world():
    w = compile(closure_layout(), seed=0)
    for _ in range(5):
        w.step(Control(throttle=0.5))
    h = w.state_hash()
    for bad in (Control(throttle=math.nan), Control(steer=math.inf), Control(brake=-math.inf),
                Control(steer=1.5), (0.5, 0.0, 0.0)):
        with pytest.raises(AgentFault):
            w.step(bad)
    assert w.state_hash() == h and w.tick == 5


def test_render_topdown_draws_to_scale():
    w = compile(closure_layout(n_traffic=0), seed=0)
    w.ego.x, w.ego.y = 230.0, 5.4
    img = w.render_topdown(400, 200, 0.1)
    assert img.shape == (200, 400, 3) and img.dtype == np.uint8
    assert tuple(img[100, 200]) == (40, 220, 90)  # ego green at the centre
    orange = np.all(img == (255, 120, 0), axis=2)
    assert orange.sum() > 50  # cones drawn
    # a cone is 0.36 m = 3.6 px wide at 0.1 m/px: one blob is 3-5 px across
    k = int(np.argmin(np.abs(w.devices.xy[:, 0] - 235.0)))
    px = int(round((w.devices.xy[k, 0] - 230.0) / 0.1 + 200))
    py = int(round((w.devices.xy[k, 1] - 5.4) / 0.1 + 100))
    blob = orange[py - 8:py + 8, px - 8:px + 8]
    assert 3 <= blob.any(axis=0).sum() <= 6 and 3 <= blob.any(axis=1).sum() <= 6
    assert not np.array_equal(img, w.render_topdown(400, 200, 0.1, centre_xy=(0.0, 0.0)))
