"""BF++: parameter counts, shapes, anchors, metric positional encoding, loss matching, decoding, masking."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from agents.bfpp.decode import (ANCHORS, decode, distinct_options, lane_pair, reference_offset, select_option,
                                to_boundaries, work_zone_within)
from agents.bfpp.loss import bfpp_loss, masked_distance, match
from agents.bfpp.model import (BFPP, QUERIES, anchor_distances, ground_coordinates, lidar_parameter_count,
                               make_config, parameter_count, project_to_image)


def test_full_parameter_counts_match_the_paper_within_1_percent():
    cam = BFPP(make_config("full"))
    fused = BFPP(make_config("full", use_lidar=True))
    assert parameter_count(cam) == pytest.approx(33.5e6, rel=0.01)
    assert parameter_count(fused) == pytest.approx(34.77e6, rel=0.01)
    assert lidar_parameter_count(fused) == pytest.approx(1.24e6, rel=0.01)


def test_tiny_is_about_3m_and_outputs_have_the_typed_layout():
    m = BFPP(make_config("tiny")).eval()
    assert 2.5e6 < parameter_count(m) < 3.5e6
    with torch.no_grad():
        out = m(torch.zeros(2, 3, 108, 192))
    assert out["y"].shape == (2, 17, 2, 38) and out["obj"].shape == (2, 17, 2)
    assert [t for t, _, _ in QUERIES].count("lane") == 10 and [t for t, _, _ in QUERIES].count("workzone") == 6
    assert len(out["y_stages"]) == 2


def test_lidar_gate_starts_closed_so_the_fused_model_equals_its_camera_parent():
    torch.manual_seed(0)
    cam = BFPP(make_config("tiny")).eval()
    fused = BFPP(make_config("tiny", use_lidar=True)).eval()
    fused.load_state_dict(cam.state_dict(), strict=False)
    x, r = torch.randn(1, 3, 108, 192), torch.rand(1, 3, 108, 192)
    with torch.no_grad():
        assert torch.allclose(cam(x)["y"], fused(x, r)["y"], atol=1e-6)
        fused.gate.fill_(1.0)
        assert not torch.allclose(cam(x)["y"], fused(x, r)["y"], atol=1e-4)


def test_anchors_span_1_5_to_100_m_and_match_the_dataset():
    from wzbench.wave.anchors import ANCHORS_X

    a = anchor_distances().numpy()
    assert len(a) == 38 and a[0] == pytest.approx(1.5) and a[-1] == pytest.approx(100.0)
    assert np.all(np.diff(a) > 0)
    assert np.allclose(a, ANCHORS_X)


def test_ground_plane_encoding_inverts_the_projection():
    cfg = make_config("tiny")
    # a ground point projected into the image and back through the flat-ground model
    x, y = torch.tensor([12.0]), torch.tensor([1.5])
    uv = project_to_image(cfg, x, y, 0.0)[0]
    u = (uv[0] + 1) / 2 * cfg.image_width
    v = (uv[1] + 1) / 2 * cfg.image_height
    # build a 1x1 "token" grid centred on that pixel by asking for the full-resolution grid
    g = ground_coordinates(cfg, cfg.image_height, cfg.image_width).reshape(cfg.image_height, cfg.image_width, 4)
    gx, gy = g[int(v), int(u), 0] * 100, g[int(v), int(u), 1] * 20
    assert float(gx) == pytest.approx(12.0, rel=0.08)
    assert float(gy) == pytest.approx(1.5, abs=0.25)
    # the horizon: rows above it are not on the ground
    horizon = cfg.image_height / 2 - (cfg.image_width / 2) * math.tan(math.radians(15))
    assert g[int(horizon) - 2, 0, 2] == 0 and g[int(horizon) + 2, 0, 2] == 1


def _targets(a):
    def ent(curves, vis):
        return {"y": torch.stack(curves), "vis": torch.stack(vis), "range": torch.tensor([[1.5, 60.0]] * len(curves))}

    ones = torch.ones(38)
    return {"lane": ent([-1.7 + 0 * a, 1.7 + 0 * a], [ones, ones]), "workzone": ent([2.5 + 0.02 * a], [(a < 60).float()]),
            "trajectory": ent([0 * a], [(a < 30).float()])}


def test_masked_distance_and_typed_matching():
    a = anchor_distances()
    pred = torch.stack([2.0 + 0 * a, -2.0 + 0 * a, 10 + 0 * a])
    gt = {"y": torch.stack([-1.7 + 0 * a, 1.7 + 0 * a]), "vis": torch.ones(2, 38)}
    d = masked_distance(pred, gt["y"], gt["vis"])
    assert d[0, 1] == pytest.approx(0.3, abs=1e-5) and d[1, 0] == pytest.approx(0.3, abs=1e-5)
    rows, cols = match(pred, gt)
    assert dict(zip(rows.tolist(), cols.tolist())) == {0: 1, 1: 0}
    vis = torch.zeros(1, 38)
    vis[0, :5] = 1  # only the first five anchors count
    far = pred[:1].clone()
    far[0, 5:] = 100.0
    assert masked_distance(far, pred[:1], vis)[0, 0] == pytest.approx(0.0)


def test_quality_objectness_target_scores_the_match():
    """binary: every matched query's target is 1; quality: 2^-(cost / 0.5 m)^2 for lane / work-zone curves, i.e.
    1 for a perfect curve, 0.5 at the F1 threshold (0.5 m), 1/16 at 1 m, and 1 for trajectory options; the
    matched costs come back from match()."""
    from agents.bfpp.loss import objectness_target

    cost = np.array([0.0, 0.25, 0.5, 1.0])
    assert objectness_target(cost, "binary").tolist() == [1.0] * 4
    assert objectness_target(cost, "quality") == pytest.approx([1.0, 2 ** -0.25, 0.5, 1 / 16])
    assert objectness_target(cost, "quality", "workzone") == pytest.approx([1.0, 2 ** -0.25, 0.5, 1 / 16])
    assert objectness_target(cost, "quality", "trajectory").tolist() == [1.0] * 4  # option confidence
    with pytest.raises(ValueError):
        objectness_target(cost, "soft")
    a = anchor_distances()
    pred = torch.stack([2.0 + 0 * a, -2.0 + 0 * a, 10 + 0 * a])
    gt = {"y": torch.stack([-1.7 + 0 * a, 1.7 + 0 * a]), "vis": torch.ones(2, 38)}
    rows, cols, c = match(pred, gt, with_cost=True)
    assert c == pytest.approx([0.3, 0.3], abs=1e-5)
    # the loss differs between the two targets only through L_obj
    torch.manual_seed(0)
    m = BFPP(make_config("tiny"))
    out = m(torch.rand(1, 3, 108, 192))
    tgt = [{t: {"y": gt["y"][:1], "vis": gt["vis"][:1], "range": torch.tensor([[0.0, 40.0]])}
            for t in ("lane", "workzone", "trajectory")}]
    _, lb = bfpp_loss(out, tgt, "binary")
    _, lq = bfpp_loss(out, tgt, "quality")
    assert lb["obj"] != lq["obj"] and all(lb[k] == lq[k] for k in ("point", "vis", "range", "ref"))


def test_objectness_in_the_matching_cost_prefers_the_confident_duplicate():
    """Two queries draw the same curve (0.1 m apart): by distance alone the nearer one is matched; with
    match_objectness w the cost is distance - w x objectness, so the confident one is, and the reported cost
    stays the distance."""
    a = anchor_distances()
    pred = torch.stack([1.6 + 0 * a, 1.8 + 0 * a, -5.0 + 0 * a])
    gt = {"y": torch.stack([1.65 + 0 * a]), "vis": torch.ones(1, 38)}
    logits = torch.tensor([-2.0, 2.0, 3.0])  # objectness 0.12, 0.88, 0.95
    assert match(pred, gt)[0].tolist() == [0]
    assert match(pred, gt, obj_logits=logits)[0].tolist() == [0]  # weight 0: the logits are not read
    rows, cols, c = match(pred, gt, with_cost=True, obj_logits=logits, obj_weight=0.5)
    assert rows.tolist() == [1] and c == pytest.approx([0.15], abs=1e-5)
    # a confident query 6.65 m off never wins over a near one
    assert match(pred[[0, 2]], gt, obj_logits=logits[[0, 2]], obj_weight=0.5)[0].tolist() == [0]
    # in bfpp_loss: make the lane query farthest from the curve the confident one; with a large weight it is
    # matched (a larger point loss), while the trajectory options' matching stays by distance
    from agents.bfpp.loss import TYPE_QUERIES

    torch.manual_seed(0)
    out = {k: v.detach().clone() if torch.is_tensor(v) else v
           for k, v in BFPP(make_config("tiny"))(torch.rand(1, 3, 108, 192)).items()}
    tgt = [{t: {"y": gt["y"], "vis": gt["vis"], "range": torch.tensor([[0.0, 40.0]])}
            for t in ("lane", "workzone", "trajectory")}]
    lanes = TYPE_QUERIES["lane"]
    far = lanes[int((out["y"][0, lanes, 0] - gt["y"][0]).abs().mean(-1).argmax())]
    out["obj"][0, lanes, 0] = -10.0
    out["obj"][0, far, 0] = 10.0
    _, by_distance = bfpp_loss(out, tgt)
    _, by_confidence = bfpp_loss(out, tgt, match_objectness=100.0)
    assert by_confidence["point"] > by_distance["point"] and by_confidence["obj"] < by_distance["obj"]


def test_loss_decreases_when_fitting_one_scene():
    torch.manual_seed(0)
    m = BFPP(make_config("tiny"))
    opt = torch.optim.AdamW(m.parameters(), 1e-3)
    x = torch.randn(1, 3, 108, 192)
    tg = [_targets(anchor_distances())]
    first = None
    for _ in range(12):
        loss, logs = bfpp_loss(m(x), tg)
        first = first if first is not None else logs["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert logs["total"] < 0.5 * first
    assert set(logs) == {"point", "vis", "obj", "range", "ref", "total"}


def _fake_out(traj_y, scores):
    out = {"y": torch.zeros(1, 17, 2, 38), "vis": torch.full((1, 17, 2, 38), 5.0), "obj": torch.full((1, 17, 2), -9.0),
           "range": torch.tensor([1.5, 30.0]).expand(1, 17, 2, 2).clone()}
    out["y"][0, 0, 0], out["y"][0, 0, 1] = traj_y
    out["obj"][0, 0] = torch.logit(torch.tensor(scores))
    return out


def test_command_masking_picks_the_compatible_option():
    a = torch.as_tensor(ANCHORS, dtype=torch.float32)
    left, right = -0.15 * a, 0.15 * a
    ents = decode(_fake_out((left, right), [0.9, 0.6]))
    assert select_option(ents, "RIGHT")["option"] == 1
    assert select_option(ents, "LEFT")["option"] == 0
    assert select_option(ents, "LANEFOLLOW")["score"] == pytest.approx(0.9, abs=1e-5)
    # LANEFOLLOW masks nothing: the confident option wins even when the other stays nearer the lane (a shift)
    shift = decode(_fake_out((0.1 * a, 0 * a), [0.8, 0.6]))
    assert distinct_options(shift) is not None
    assert select_option(shift, "LANEFOLLOW")["option"] == 0
    assert select_option(shift, "STRAIGHT")["option"] == 1  # STRAIGHT keeps the one nearer the current lane
    same = decode(_fake_out((0 * a, 0.01 * a), [0.4, 0.8]))
    assert select_option(same, "LEFT")["option"] == 1  # not distinct: highest confidence wins


def test_decoded_boundaries_are_cubics_in_the_paper_schema():
    a = torch.as_tensor(ANCHORS, dtype=torch.float32)
    ents = decode(_fake_out((0.001 * a**2, 0 * a), [0.9, 0.2]))
    bounds = to_boundaries(ents)
    assert [b["boundary_type"] for b in bounds] == ["driving_center_line"]
    c = bounds[0]["coefficients"]
    assert len(c) == 4 and c[1] == pytest.approx(0.001, abs=1e-6)
    assert bounds[0]["y_range"][1] <= 30.0 + 1e-6


def test_the_most_confident_trajectory_option_is_always_output():
    a = torch.as_tensor(ANCHORS, dtype=torch.float32)
    ents = decode(_fake_out((0 * a, 0.1 * a), [0.3, 0.2]))  # both options below the 0.5 threshold
    bounds = to_boundaries(ents)
    assert [b["boundary_type"] for b in bounds] == ["driving_center_line"]
    assert bounds[0]["score"] == pytest.approx(max(e["score"] for e in ents if e["type"] == "trajectory"))
    assert bounds[0]["coefficients"][2] == pytest.approx(0.0, abs=1e-6)  # option 0 (the straight one), not 1
    both = to_boundaries(decode(_fake_out((0 * a, 0.1 * a), [0.9, 0.8])))
    assert [b["boundary_type"] for b in both] == ["driving_center_line"] * 2


def _ent(kind, y, score=0.9, rng=(1.5, 100.0), vis=None):
    y = np.broadcast_to(np.asarray(y, dtype=np.float32), ANCHORS.shape).copy()
    return {"type": kind, "query": 0, "option": 0, "y": y, "vis": np.ones(38, bool) if vis is None else vis,
            "score": score, "range": np.array(rng, dtype=np.float32)}


def test_lane_pair_needs_a_consistent_adjacent_pair():
    lanes = [_ent("lane", -1.75), _ent("lane", 1.75), _ent("lane", 5.25)]
    assert lane_pair(lanes, 6.0) == [(-1.75, 1.75), (-1.75, 1.75)]  # the nearest boundary on each side
    assert lane_pair(lanes[1:], 6.0) is None  # no left boundary
    assert lane_pair([_ent("lane", -3.5), _ent("lane", 3.5)], 6.0) is None  # 7 m apart: not one lane
    assert lane_pair([_ent("lane", -1.75), _ent("lane", 1.75 + 0.1 * ANCHORS)], 6.0) is None  # 3.5 -> 4.1 m: 0.6 m
    assert lane_pair([_ent("lane", -1.75), _ent("lane", 1.75, rng=(1.5, 10.0))], 6.0) is None  # not seen at 12 m
    hidden = np.ones(38, bool)
    hidden[np.argmin(np.abs(ANCHORS - 6.0))] = False
    assert lane_pair([_ent("lane", -1.75), _ent("lane", 1.75, vis=hidden)], 6.0) is None


def test_work_zone_within_measures_the_nearest_visible_anchor():
    far = _ent("workzone", 3.0, rng=(30.0, 60.0))  # nearest anchor in range: the first at >= 30 m
    first = ANCHORS[ANCHORS >= 30.0 - 1e-6].min()
    assert work_zone_within([far], float(np.hypot(first, 3.0)) + 1e-3)
    assert not work_zone_within([far], 25.0)
    assert not work_zone_within([_ent("lane", 3.0)], 100.0)  # only work-zone boundaries count


def test_reference_offset_snaps_to_the_lane_midpoint_except_near_work_zones():
    lanes = [_ent("lane", -1.5), _ent("lane", 2.1)]  # midpoint +0.3 m
    traj = _ent("trajectory", 0.8)
    assert reference_offset(lanes + [traj], traj, 6.0) == (pytest.approx(0.3), True)
    leaving = _ent("trajectory", 0.5 * ANCHORS / 6.0)  # 0.5 m at 6 m, 1.0 m at 12 m: inside, inside
    assert reference_offset(lanes + [leaving], leaving, 6.0)[1]
    exiting = _ent("trajectory", 0.2 * ANCHORS)  # 1.2 m at 6 m (inside), 2.4 m at 12 m (outside): follow it
    assert reference_offset(lanes + [exiting], exiting, 6.0) == (pytest.approx(1.2, abs=1e-4), False)
    near_wz = _ent("workzone", 3.0, rng=(10.0, 40.0))  # ~10.4 m away
    assert reference_offset(lanes + [traj, near_wz], traj, 6.0) == (pytest.approx(0.8), False)
    far_wz = _ent("workzone", 3.0, rng=(40.0, 90.0))
    assert reference_offset(lanes + [traj, far_wz], traj, 6.0)[1]
    assert reference_offset(lanes, None, 6.0) == (0.0, False)
