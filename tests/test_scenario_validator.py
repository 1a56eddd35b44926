"""The measuring validator: each rule, broken in a hand-made copy of a catalogue layout, is caught from the
geometry (device positions projected on the lane, lane widths), whatever the recorded numbers say."""
import copy
from pathlib import Path

import numpy as np
import pytest

from wzbench.scenarios import measure as MS
from wzbench.scenarios import mutcd
from wzbench.scenarios.frenet import ReferenceLine
from wzbench.scenarios.layout_io import load_layout
from wzbench.scenarios.validate import validate_layout

LAYOUTS = Path(__file__).resolve().parents[1] / "scenarios" / "layouts"


def _lay(name: str):
    return load_layout(LAYOUTS / f"{name}.json")


def _el(lay, kind: str, nth: int = 0):
    return [e for e in lay.work_zone.elements if e.kind == kind][nth]


def _move(lay, ids, ds: float = 0.0, dd: float = 0.0, scale_from: float | None = None, factor: float = 1.0):
    """Move devices along (ds) and across (dd) the road, or scale their stations about `scale_from`."""
    frame = MS.RoadFrame(lay)
    ref = ReferenceLine(lay.road.reference, lay.road.origin)
    by = {d.device_id: d for d in lay.devices}
    for i in ids:
        dev = by[i]
        (s,), (d,) = frame.project([[dev.x, dev.y]])
        if scale_from is not None:
            s = scale_from + (s - scale_from) * factor
        (dev.x, dev.y), = ref.to_world(np.array([s + ds]), np.array([d + dd]))


def _problems(lay, needle: str) -> list[str]:
    return [p for p in validate_layout(lay) if needle in p]


def test_the_catalogue_layouts_used_here_are_valid():
    for name in ("town04_lane_closure_merge_01", "town01_lane_shift_return_01", "town03_lane_closure_merge_01",
                 "town04_exit_ramp_01"):
        assert validate_layout(_lay(name)) == [], name


def test_a_short_merging_taper_is_caught_from_its_devices_not_its_record():
    lay = _lay("town04_lane_closure_merge_01")
    el = _el(lay, "merging_taper")
    _move(lay, el.device_ids, scale_from=el.s_start, factor=0.5)  # the devices say half; the record still says all
    msg = _problems(lay, "merging_taper")
    assert msg and "MUTCD 6C.08" in msg[0]
    # W is the closed lane's width (3.6 m), not the device line's offset: 2.237 W v at 65 mph = 234 m
    need = mutcd.taper_length(3.6, lay.road.speed_limit)
    assert f"required >= {need:.1f} m" in msg[0] and "W = 3.60 m, the width of f2" in msg[0]


def test_a_short_shifting_taper_is_caught():
    lay = _lay("town01_lane_shift_return_01")
    el = _el(lay, "shifting_taper")
    _move(lay, el.device_ids, scale_from=el.s_start, factor=0.6)
    assert _problems(lay, "shifting_taper") and "MUTCD 6C.08" in _problems(lay, "shifting_taper")[0]


def test_wide_device_spacing_on_a_taper_and_a_tangent_is_caught():
    lay = _lay("town03_lane_closure_merge_01")
    taper = _el(lay, "merging_taper")
    mid = taper.device_ids[len(taper.device_ids) // 2]
    lay.devices = [d for d in lay.devices if d.device_id != mid]
    assert any("merging_taper" in p and "device spacing" in p and "6F.63" in p for p in validate_layout(lay))
    lay = _lay("town10_lane_closure_merge_01")
    ws = _el(lay, "work_space")
    point = [i for i in ws.device_ids[1:-1]]
    lay.devices = [d for d in lay.devices if d.device_id not in point[::2]]
    assert any("work_space" in p and ("device spacing" in p or "joint" in p) for p in validate_layout(lay))


def test_a_short_buffer_is_caught_by_the_family_rule():
    lay = _lay("town03_lane_closure_merge_01")
    taper = [e for e in lay.work_zone.elements if e.kind == "merging_taper"][-1]
    buf = mutcd.buffer_length(lay.road.speed_limit)
    _move(lay, taper.device_ids, ds=0.4 * buf)  # the taper slides into the buffer
    msg = _problems(lay, "buffer after merging_taper")
    assert msg and "1 B" in msg[0] and "Table 6C-2" in msg[0]


def test_a_worker_on_the_traffic_side_and_a_short_work_space_are_caught():
    lay = _lay("town04_lane_closure_merge_01")
    worker = next(p for p in lay.props if p.kind == "worker")
    frame = MS.RoadFrame(lay)
    ref = ReferenceLine(lay.road.reference, lay.road.origin)
    (s,), _ = frame.project([[worker.x, worker.y]])
    (worker.x, worker.y), = ref.to_world(np.array([s]), np.array([5.4]))  # in the open lane
    assert any("traffic side" in p for p in validate_layout(lay))
    lay = _lay("town04_lane_closure_merge_01")
    ws = _el(lay, "work_space")
    lay.devices = [d for d in lay.devices if d.device_id not in ws.device_ids[len(ws.device_ids) // 2:]]
    assert any("work space asked for" in p for p in validate_layout(lay))


def test_a_short_downstream_taper_is_caught():
    lay = _lay("town03_lane_closure_merge_01")
    el = _el(lay, "downstream_taper")
    _move(lay, el.device_ids, scale_from=el.s_start, factor=0.4)
    assert any("downstream_taper" in p and "required >= 15.0 m" in p for p in validate_layout(lay))


def test_advance_signs_at_the_wrong_spacing_are_caught():
    lay = _lay("town04_exit_ramp_01")
    sign = min((p for p in lay.props if p.kind == "sign"), key=lambda p: p.prop_id)  # the farthest upstream
    frame = MS.RoadFrame(lay)
    ref = ReferenceLine(lay.road.reference, lay.road.origin)
    (s,), (d,) = frame.project([[sign.x, sign.y]])
    (sign.x, sign.y), = ref.to_world(np.array([s + 400.0]), np.array([d]))
    msg = [p for p in validate_layout(lay) if "advance_sign" in p]
    assert msg and "Table 6C-1" in msg[0] and "freeway" in msg[0]


def test_a_freeway_closure_without_its_arrow_board_is_caught():
    lay = _lay("town04_lane_closure_merge_01")
    assert any(d.type == "arrow_board" for d in lay.devices)
    lay.devices = [d for d in lay.devices if d.type != "arrow_board"]
    msg = _problems(lay, "arrow board")
    assert msg and "6F.61" in msg[0]


def test_a_label_that_is_not_placed_is_caught():
    lay = _lay("town01_fork_01")
    lay.device_type = "movable_barrier"
    assert _problems(lay, "device_type: label 'movable_barrier'")


def test_a_hand_edited_record_cannot_hide_a_short_taper():
    lay = _lay("town04_lane_closure_merge_01")
    el = _el(lay, "merging_taper")
    short = copy.deepcopy(lay)
    _move(short, el.device_ids, scale_from=el.s_start, factor=0.5)
    for e in short.work_zone.elements:  # lie in the record: a longer taper and no minimum
        e.length_min, e.spacing_max = 0.0, 0.0
    short.work_zone.offset = 0.5
    assert _problems(short, "merging_taper")


@pytest.mark.parametrize("name", ["town04_lane_closure_merge_0%d" % k for k in range(1, 5)] +
                         ["town04_exit_ramp_0%d" % k for k in range(1, 5)])
def test_every_town04_lane_closure_has_an_arrow_board(name):
    lay = _lay(name)
    boards = [d for d in lay.devices if d.type == "arrow_board"]
    tapers = [e for e in lay.work_zone.elements if e.kind == "merging_taper"]
    assert len(boards) == len(tapers) >= 1
