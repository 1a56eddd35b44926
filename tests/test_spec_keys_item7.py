"""Spec keys of issue 39 item 7: work_zone.device_spacing_m, work_zone.downstream_taper_m, props.workers and
work_zone.junction_distance_m. Each is honoured (measured on the built layout, under the v2 and the v4 rules),
refused out of its range with one line naming the file, the key, the value and the allowed range (exit code 2),
refused on a family that does not use it, and, where the validator measures the rule, refused by the validator in a
hand-broken layout. The committed catalogue, which sets none of them, is rebuilt byte for byte by
tests/test_scenario_specs.py."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from wzbench.cli import main
from wzbench.errors import InputError
from wzbench.scenarios import measure as MS
from wzbench.scenarios import model as M
from wzbench.scenarios import mutcd
from wzbench.scenarios.frenet import ReferenceLine
from wzbench.scenarios.spec import build_from_spec, spec_from_dict
from wzbench.scenarios.validate import check_spacing, validate_layout
from wzbench.sim.movers import Walker

CLOSURE = {"layout_id": "k7", "town_style": "town03", "family": "lane_closure_merge", "seed": 4,
           "work_zone": {"device_type": "drum", "workspace_length_m": 80}}  # 40 mph, one lane closed
EXIT = {"layout_id": "k7x", "town_style": "town04", "family": "exit_ramp", "seed": 5}
FORK = {"layout_id": "k7f", "town_style": "town03", "family": "fork", "seed": 2}
DETOUR = {"layout_id": "k7d", "town_style": "town05", "family": "merge_detour_return", "seed": 202605100}


def _with(spec: dict, section: str, **values) -> dict:
    out = copy.deepcopy(spec)
    out[section] = {**out.get(section, {}), **values}
    return out


def _build(spec: dict, rules: str | None = None) -> M.Layout:
    return build_from_spec(spec_from_dict(spec, f"{spec['layout_id']}.json"), rules=rules)


def _refused(tmp_path: Path, capsys, spec: dict) -> str:
    """The one-line refusal of `wzbench scenarios author` (exit code 2) for a spec file."""
    path = tmp_path / f"{spec['layout_id']}.json"
    path.write_text(json.dumps(spec))
    assert main(["scenarios", "author", str(path), "--out", str(tmp_path / "out"), "--no-atlas"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0] and str(path) in err[0]
    assert not (tmp_path / "out").exists()
    return err[0]


def _lines(lay: M.Layout, kinds: tuple[str, ...]) -> list[MS.DeviceLine]:
    frame = MS.RoadFrame(lay)
    return [ln for ln in MS.device_lines(lay, frame) if ln.kind in kinds and len(ln.s) >= 2]


def _gaps(line: MS.DeviceLine) -> np.ndarray:
    """Gaps between consecutive devices along the road, as the validator measures them (from the line's start)."""
    s = np.concatenate([[line.s_first], line.s]) if line.s_first < line.s[0] - 1e-9 else line.s
    return np.diff(s)


def _move(lay: M.Layout, obj, ds: float) -> None:
    """Move a device or a prop `ds` along the road."""
    frame, ref = MS.RoadFrame(lay), ReferenceLine(lay.road.reference, lay.road.origin)
    (s,), (d,) = frame.project([[obj.x, obj.y]])
    (obj.x, obj.y), = ref.to_world(np.array([s + ds]), np.array([d]))


# ---- work_zone.device_spacing_m {taper_m, tangent_m}: the longest gap between devices, MUTCD 6F.63 at most

TAPERS, TANGENTS = ("shoulder_taper", "merging_taper"), ("buffer", "work_space")


@pytest.mark.parametrize("rules", ["v2", "v4"])
def test_device_spacing_is_the_longest_gap_on_tapers_and_tangents(rules):
    default = _build(CLOSURE, rules)
    lay = _build(_with(CLOSURE, "work_zone", device_spacing_m={"taper_m": 5.0, "tangent_m": 8.0}), rules)
    for kinds, asked in ((TAPERS, 5.0), (TANGENTS, 8.0)):
        lines = _lines(lay, kinds)
        assert {ln.kind for ln in lines} == set(kinds)
        gaps = np.concatenate([_gaps(ln) for ln in lines])
        assert gaps.max() <= asked + 1e-9  # placement noise included
        assert asked - 2.0 <= float(np.median(gaps)) <= asked  # placed at about the asked spacing, not tighter
        before = sum(len(ln.s) for ln in _lines(default, kinds))
        assert sum(len(ln.s) for ln in lines) > before  # the default spaces them wider (0.9 x the maximum)
    downstream = [np.diff(ln.s) for ln in _lines(lay, ("downstream_taper",))]
    assert all(g.max() <= mutcd.DOWNSTREAM_SPACING for g in downstream)  # about 20 ft: not a taper_m line
    # the MUTCD maximum itself (stated to 0.1 m, rounded down) is honoured and passes the validator
    top = _build(_with(CLOSURE, "work_zone", device_spacing_m={"taper_m": 12.1, "tangent_m": 24.3}), rules)
    assert max(_gaps(ln).max() for ln in _lines(top, TAPERS)) <= 12.1
    assert max(_gaps(ln).max() for ln in _lines(top, TANGENTS)) <= 24.3 and not validate_layout(top)


@pytest.mark.parametrize("zone, key, needle", [
    ({"device_spacing_m": {"taper_m": 14}}, "work_zone.device_spacing_m.taper_m",
     "14 m is above the maximum spacing on a taper at 40 mph (1.0 x the speed in mph, in ft; MUTCD 6F.63) "
     "(allowed: 3.0-12.1)"),
    ({"device_spacing_m": {"tangent_m": 24.4}}, "work_zone.device_spacing_m.tangent_m",
     "24.4 m is above the maximum spacing on a tangent at 40 mph (2.0 x the speed in mph, in ft; MUTCD 6F.63) "
     "(allowed: 3.0-24.3)"),
    ({"device_spacing_m": {"tangent_m": 2}}, "work_zone.device_spacing_m.tangent_m",
     "2 is out of range (allowed: 3.0-45.6)"),
    ({"device_spacing_m": {"taper": 5}}, "work_zone.device_spacing_m.taper", "unknown key (allowed: taper_m, tangent_m)"),
    ({"device_spacing_m": 5}, "work_zone.device_spacing_m", "expected an object {taper_m, tangent_m}"),
    ({"device_type": "jersey_barrier", "device_spacing_m": {"tangent_m": 10}}, "work_zone.device_spacing_m.tangent_m",
     "10 m, but the buffer's jersey_barrier segments stand end to end (MUTCD 6F.85) (allowed: with a point "
     "work_zone.device_type"),
])
def test_device_spacing_out_of_range_is_one_line(tmp_path, capsys, zone, key, needle):
    line = _refused(tmp_path, capsys, _with(CLOSURE, "work_zone", **zone))
    assert f"{key}: {needle}" in line


def test_device_spacing_keys_a_layout_cannot_use_are_refused(tmp_path, capsys):
    line = _refused(tmp_path, capsys, _with(FORK, "work_zone", device_spacing_m={"taper_m": 5}))
    assert "work_zone.device_spacing_m.taper_m: not used by family fork (used by: lane_closure_merge" in line
    fork = _build(_with(FORK, "work_zone", device_spacing_m={"tangent_m": 6}))  # the gore's lines are tangents
    assert max(_gaps(ln).max() for ln in _lines(fork, ("work_space",))) <= 6.0
    two_lane = {"layout_id": "k7o", "town_style": "town01", "family": "merge_detour_return", "seed": 202600000,
                "work_zone": {"device_spacing_m": {"taper_m": 5}}}  # v4: its only taper is the one-lane taper
    line = _refused(tmp_path, capsys, two_lane)
    assert "work_zone.device_spacing_m.taper_m: 5 m, but this merge_detour_return layout has no taper whose " \
           "devices it spaces (allowed: leave it out)" in line


def test_the_validator_refuses_a_gap_past_the_mutcd_maximum():
    lay = _build(_with(CLOSURE, "work_zone", device_spacing_m={"tangent_m": 24.3}))
    ws = next(e for e in lay.work_zone.elements if e.kind == "work_space")
    broken = copy.deepcopy(lay)
    broken.devices = [d for d in broken.devices if d.device_id != ws.device_ids[len(ws.device_ids) // 2]]
    assert any("work_space" in p and "device spacing" in p and "required <= 24.32 m" in p and "6F.63" in p
               for p in validate_layout(broken))
    # a v4 median crossover's devices are spaced as a taper's (checked since this item; before, not at all)
    detour = _build(DETOUR)
    cross = next(e for e in detour.work_zone.elements if e.kind == "crossover")
    lines = MS.device_lines(detour, MS.RoadFrame(detour))
    assert not [p for p in check_spacing(detour, lines) if "crossover" in p]
    gone = set(cross.device_ids[1:-1:2])  # every other device: gaps about 1.8 x the maximum
    broken = copy.deepcopy(detour)
    broken.devices = [d for d in broken.devices if d.device_id not in gone]
    lines = MS.device_lines(broken, MS.RoadFrame(broken))
    limit = mutcd.taper_spacing_max(broken.work_zone.approach_speed)
    assert any(p.startswith("crossover") and f"required <= {limit:.2f} m (S ft on a taper" in p
               for p in check_spacing(broken, lines))


# ---- work_zone.downstream_taper_m: 50-100 ft a lane it returns (MUTCD Table 6C-3)

@pytest.mark.parametrize("rules", ["v2", "v4"])
def test_downstream_taper_length_is_honoured(rules):
    default = _build(CLOSURE, rules)
    lay = _build(_with(CLOSURE, "work_zone", downstream_taper_m=28.0), rules)
    el = next(e for e in lay.work_zone.elements if e.kind == "downstream_taper")
    assert el.s_end - el.s_start == pytest.approx(28.0)
    line, = _lines(lay, ("downstream_taper",))
    assert line.length == pytest.approx(28.0, abs=1.0)  # measured from the devices (the validator's tolerance)
    # nothing upstream moves: the transition, buffer and work space are where the default put them
    keep = lambda x: [(e.kind, e.s_start, e.s_end) for e in x.work_zone.elements  # noqa: E731
                      if e.kind in ("merging_taper", "buffer", "work_space")]
    assert keep(lay) == keep(default)


def test_a_two_lane_closure_takes_100_ft_a_lane(tmp_path, capsys):
    two = {"layout_id": "k7t", "town_style": "town04", "family": "lane_closure_merge", "seed": 1,
           "road": {"lanes_per_direction": 3}, "work_zone": {"closed_lanes": ["right", "right2"]}}
    lay = _build(_with(two, "work_zone", downstream_taper_m=60.96))  # validated: 60.96 m for two lanes
    line, = _lines(lay, ("downstream_taper",))
    assert line.length == pytest.approx(60.96, abs=1.0)
    line = _refused(tmp_path, capsys, _with(two, "work_zone", downstream_taper_m=61))
    assert "work_zone.downstream_taper_m: 61 m is above 100 ft a lane for the 2 lane(s) it returns (MUTCD Table " \
           "6C-3) (allowed: 15.24-60.96)" in line


@pytest.mark.parametrize("spec, needle", [
    (_with(CLOSURE, "work_zone", downstream_taper_m=31), "work_zone.downstream_taper_m: 31 m is above 100 ft a "
     "lane for the 1 lane(s) it returns (MUTCD Table 6C-3) (allowed: 15.24-30.48)"),
    (_with(CLOSURE, "work_zone", downstream_taper_m=15), "work_zone.downstream_taper_m: 15 is out of range "
     "(allowed: 15.24-152.4)"),
    ({"layout_id": "k7s", "town_style": "town01", "family": "lane_shift_return", "seed": 1,
      "work_zone": {"downstream_taper_m": 20}}, "work_zone.downstream_taper_m: not used by family lane_shift_return: "
     "its lanes come back through a return taper (used by: lane_closure_merge"),
    (_with(FORK, "work_zone", downstream_taper_m=20), "work_zone.downstream_taper_m: not used by family fork: its "
     "gore has no downstream taper"),
])
def test_downstream_taper_out_of_range_is_one_line(tmp_path, capsys, spec, needle):
    assert needle in _refused(tmp_path, capsys, spec)


def test_the_validator_refuses_a_downstream_taper_past_100_ft_a_lane():
    lay = _build(_with(CLOSURE, "work_zone", downstream_taper_m=30.48))
    assert not validate_layout(lay)
    el = next(e for e in lay.work_zone.elements if e.kind == "downstream_taper")
    broken = copy.deepcopy(lay)
    for k, d in enumerate(d for d in broken.devices if d.device_id in el.device_ids):
        _move(broken, d, 2.0 * k)  # stretched: each device 2 m farther from the one before
    assert any("downstream_taper" in p and "required <= 30.5 m (100 ft per lane, 1 lane(s)" in p
               for p in validate_layout(broken))


# ---- props.workers [{s_m, d_m, walk_m}]: inside the work space, s from its start, d from the device line's face

WORKERS = [{"s_m": 4.0, "d_m": 0.5}, {"s_m": 10.0, "d_m": 0.8, "walk_m": 15.0}]


def _worker_frame(lay: M.Layout) -> tuple[list, list, float]:
    """Workers' (s, d) measured from the work space's start and the device line's face; the work space's start."""
    ws = next(e for e in lay.work_zone.elements if e.kind == "work_space")
    half = M.DEVICE_SIZES[lay.device_type][1] / 2
    workers = [p for p in lay.props if p.kind == "worker"]
    s, d = MS.RoadFrame(lay).project([[p.x, p.y] for p in workers])
    return [(float(a - ws.s_start), float(abs(b - ws.d_start) - half)) for a, b in zip(s, d)], workers, ws.s_start


@pytest.mark.parametrize("rules", ["v2", "v4"])
def test_workers_stand_and_walk_where_asked(rules):
    lay = _build(_with(CLOSURE, "props", workers=WORKERS), rules)
    placed, workers, s0 = _worker_frame(lay)
    assert placed == [pytest.approx((4.0, 0.5), abs=1e-6), pytest.approx((10.0, 0.8), abs=1e-6)]
    walk, = lay.walks  # the asked walk only: the drawn workers are replaced, and the first one stands (v4 too)
    assert walk.prop_id == workers[1].prop_id and walk.phase == 0.0 and 0.9 <= walk.speed <= 1.4
    s, _ = MS.RoadFrame(lay).project(walk.points)
    assert (s.min() - s0, s.max() - s0) == (pytest.approx(10.0, abs=1e-6), pytest.approx(25.0, abs=1e-6))
    x, y, _ = Walker(walk).pose(0.0)
    assert (x, y) == (pytest.approx(workers[1].x, abs=1e-6), pytest.approx(workers[1].y, abs=1e-6))
    empty = _build(_with(CLOSURE, "props", workers=[]), rules)  # an empty list: nobody in the work space
    assert not [p for p in empty.props if p.kind == "worker"] and not empty.walks


@pytest.mark.parametrize("workers, key, needle", [
    ([{"s_m": 85, "d_m": 1}], "props.workers[0].s_m", "85 m is outside the work space's devices (allowed: 0."),
    ([{"s_m": 5, "d_m": 0.2}], "props.workers[0].d_m", "0.2 m is outside the "),
    ([{"s_m": 5, "d_m": 4.5}], "props.workers[0].d_m", "m from the device line's face into it)"),
    ([{"s_m": 70, "d_m": 0.5, "walk_m": 15}], "props.workers[0].walk_m", "15 m from s_m 70 walks past the work "
     "space's end (allowed: 0-"),
    ([{"s_m": 40, "d_m": 2.0}], "props.workers[0]", "s_m 40, d_m 2 stands or walks in a work vehicle (s_m "),
    ([{"s_m": 5}], "props.workers[0].d_m", "missing required key"),
    ([{"s_m": 5, "d_m": 1, "x_m": 1}], "props.workers[0].x_m", "unknown key (allowed: s_m, d_m, walk_m)"),
    ({"s_m": 5, "d_m": 1}, "props.workers", "expected a list of at most 10"),
])
def test_a_worker_outside_the_work_space_is_one_line(tmp_path, capsys, workers, key, needle):
    line = _refused(tmp_path, capsys, _with(CLOSURE, "props", workers=workers))
    assert f"{key}: " in line and needle in line


def test_a_walk_needs_moving_workers_and_the_stated_bounds_are_honoured(tmp_path, capsys):
    line = _refused(tmp_path, capsys, _with(CLOSURE, "props", moving_workers=False,
                                            workers=[{"s_m": 5, "d_m": 1, "walk_m": 5}]))
    assert "props.workers[0].walk_m: 5 m, but props.moving_workers is false (allowed: 0)" in line
    with pytest.raises(InputError, match=r"props\.workers\[0\]\.s_m: .*\(allowed: ([0-9.]+)-([0-9.]+),") as exc:
        _build(_with(CLOSURE, "props", workers=[{"s_m": 399, "d_m": 1}]))
    lo, hi = (float(x) for x in exc.value.args[-1].split("allowed: ")[1].split(",")[0].split("-"))
    with pytest.raises(InputError, match=r"props\.workers\[0\]\.d_m: .*\(allowed: 0\.3-") as exc:
        _build(_with(CLOSURE, "props", workers=[{"s_m": lo, "d_m": 9}]))
    d_hi = float(str(exc.value).split("allowed: 0.3-")[1].split(",")[0])
    lay = _build(_with(CLOSURE, "props", workers=[{"s_m": lo, "d_m": 0.3, "walk_m": hi - lo},
                                                  {"s_m": hi, "d_m": d_hi}]))
    assert not validate_layout(lay) and len(lay.walks) == 1


def test_the_validator_refuses_a_worker_or_a_walk_outside_the_work_space():
    lay = _build(_with(CLOSURE, "props", workers=WORKERS))
    assert not validate_layout(lay)
    broken = copy.deepcopy(lay)
    _move(broken, next(p for p in broken.props if p.kind == "worker"), 120.0)
    assert any("stands outside every work space's devices (MUTCD 6C.06)" in p for p in validate_layout(broken))
    broken = copy.deepcopy(lay)
    frame, ref = MS.RoadFrame(broken), ReferenceLine(broken.road.reference, broken.road.origin)
    s, d = frame.project(broken.walks[0].points)
    broken.walks[0].points = ref.to_world(s + 80.0, d).tolist()
    assert any(f"walk of prop {broken.walks[0].prop_id}: walks s=" in p and "outside every work space" in p
               for p in validate_layout(broken))


# ---- work_zone.junction_distance_m: exit_ramp and fork, the two families whose road splits (model.Junction)

@pytest.mark.parametrize("rules", ["v2", "v4"])
def test_exit_ramp_junction_distance_after_the_work_space(rules):
    lay = _build(_with(EXIT, "work_zone", junction_distance_m=40.0), rules)
    junction, = lay.road.junctions
    ws = next(e for e in lay.work_zone.elements if e.kind == "work_space")  # before the exit gap
    assert junction.kind == "exit" and junction.station - ws.s_end == pytest.approx(40.0)
    assert lay.params["gap_length"] == pytest.approx(40.0 / 0.55)  # the recipe's junction: 0.55 of the gap
    line = min(_lines(lay, ("work_space",)), key=lambda ln: ln.s[0])
    assert junction.station - line.s_last == pytest.approx(40.0, abs=0.4)  # from its last device, measured


@pytest.mark.parametrize("rules", ["v2", "v4"])
def test_fork_junction_distance_to_the_gore_nose(rules):
    default = _build(FORK, rules)
    lay = _build(_with(FORK, "work_zone", junction_distance_m=30.0), rules)
    for x, want in ((default, None), (lay, 30.0)):
        junction, = x.road.junctions
        nose = next(d for d in x.devices if d.element == "buffer")  # the gore nose's device
        (s,), _ = MS.RoadFrame(x).project([[nose.x, nose.y]])
        if want is None:
            assert abs(s - junction.station - 30.0) > 5.0  # the drawn split puts it elsewhere
        else:
            assert s - junction.station == pytest.approx(want, abs=1e-6)


@pytest.mark.parametrize("spec, needle", [
    (_with(EXIT, "work_zone", junction_distance_m=12), "work_zone.junction_distance_m: 12 m is out of range: the "
     "junction stands 0.55 of the 30-400 m exit gap after the work space's end (allowed: 16.5-220.0)"),
    (_with(EXIT, "work_zone", junction_distance_m=40, exit_gap_m=80), "work_zone.junction_distance_m: give either "
     "exit_gap_m or junction_distance_m, not both"),
    (_with(FORK, "work_zone", junction_distance_m=60), "work_zone.junction_distance_m: 60 m is out of range: the "
     "gore nose stands 0.227 of the split after the junction, the branches separating by 14.0 m over 70-200 m "
     "(allowed: 15.9-45.5)"),
    (_with(FORK, "work_zone", junction_distance_m=5), "work_zone.junction_distance_m: 5 is out of range (allowed: "
     "10.0-220.0)"),
    (_with(CLOSURE, "work_zone", junction_distance_m=40), "work_zone.junction_distance_m: not used by family "
     "lane_closure_merge: its road has no junction (used by: exit_ramp, fork)"),
])
def test_junction_distance_out_of_range_is_one_line(tmp_path, capsys, spec, needle):
    assert needle in _refused(tmp_path, capsys, spec)
