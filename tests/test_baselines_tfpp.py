"""TF++-style baseline: parameter budget, shapes, BEV grid, imitation targets, TF++ controller (PID), training
checkpoint + resume."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from agents.tfpp.bev import BEV_H, BEV_W, CELL, X_MAX, Y_HALF, bev_grid, cell_of
from agents.tfpp.controller import PIDController, TFPPController
from agents.tfpp.data import (CHECKPOINT_SPACING, SPEED_CLASSES, centre_pieces, command_index, frame_targets,
                              obstacle_speed, path_checkpoints, two_hot)
from agents.tfpp.model import TFPP, TFPPConfig, parameter_count, tfpp_loss


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return TFPP(TFPPConfig()).eval()


def test_parameter_budget_is_bfpp_tiny_like_and_outputs_have_their_shapes(model):
    assert 2.7e6 < parameter_count(model) < 3.5e6
    with torch.no_grad():
        out = model(torch.zeros(2, 3, 108, 192), torch.zeros(2, 3, BEV_H, BEV_W), torch.tensor([0, 1]))
    assert out["path"].shape == (2, 10, 2) and out["speed_logits"].shape == (2, 4) and out["speed"].shape == (2,)
    assert torch.all((out["speed"] >= 0) & (out["speed"] <= max(SPEED_CLASSES)))
    # untrained path starts near the checkpoint prior (2.5 m spacing straight ahead)
    assert torch.allclose(out["path"][0, :, 0], CHECKPOINT_SPACING * torch.arange(1, 11).float(), atol=3.0)


def test_command_conditions_the_prediction(model):
    with torch.no_grad():
        x, b = torch.randn(1, 3, 108, 192), torch.rand(1, 3, BEV_H, BEV_W)
        a = model(x, b, torch.tensor([command_index("LEFT")]))["path"]
        c = model(x, b, torch.tensor([command_index("RIGHT")]))["path"]
    assert not torch.allclose(a, c)
    assert command_index("CHANGELANELEFT") == command_index("LANEFOLLOW") == 0
    assert command_index(1) == command_index("LEFT")


def test_bev_grid_puts_ground_and_obstacle_returns_in_their_cells():
    # LiDAR frame (mount z 1.7): a ground return at vehicle (10, -3) and an obstacle return at (20, 4), 1 m up
    pts = np.array([[10 - 1.6, -3.0, -1.7, 0.6]] * 3 + [[20 - 1.6, 4.0, 1.0 - 1.7, 0.9]] * 7, np.float32)
    g = bev_grid(pts)
    assert g.shape == (3, BEV_H, BEV_W) and g.dtype == np.float32
    (r0, r1), (c0, c1) = cell_of(np.array([10.0, 20.0]), np.array([-3.0, 4.0]))
    assert g[0, r0, c0] == pytest.approx(3 / 5) and g[1, r0, c0] == 0
    assert g[1, r1, c1] == pytest.approx(1.0) and g[0, r1, c1] == 0  # 7 returns clip at 5
    assert g[2, r0, c0] == pytest.approx(0.6)
    assert g.sum() == pytest.approx(3 / 5 + 1.0 + 0.6)
    assert r1 < r0  # the far edge is row 0
    assert cell_of(np.array([X_MAX - CELL / 2]), np.array([-Y_HALF + CELL / 2])) == (0, 0)
    assert bev_grid(np.zeros((0, 4), np.float32)).sum() == 0


def _doc(pieces, route_command="LANEFOLLOW"):
    return {"metadata": {"route_command": route_command},
            "boundaries": [{"boundary_type": "driving_center_line", "coefficients": c, "y_range": r, "command": cmd}
                           for c, r, cmd in pieces]}


def test_path_targets_follow_the_route_commands_centre_line_by_arc_length():
    doc = _doc([([0, 0, 0, 1.0], [0.5, 30.0], "LEFT"), ([0, 0, 0.1, -1.0], [0.5, 30.0], "RIGHT")], "RIGHT")
    ck, valid = path_checkpoints(centre_pieces(doc))
    assert valid.all()
    slope = 0.1
    s = CHECKPOINT_SPACING * np.arange(1, 11)
    assert np.allclose(ck[:, 0], s / math.sqrt(1 + slope**2), atol=0.02)
    assert np.allclose(ck[:, 1], -1.0 + slope * ck[:, 0], atol=0.02)
    # a short centre line leaves far checkpoints invalid; pieces are chained in forward order
    short = _doc([([0, 0, 0, 0.5], [12.0, 16.0], "LANEFOLLOW"), ([0, 0, 0, 0.5], [0.5, 12.0], "LANEFOLLOW")])
    ck, valid = path_checkpoints(centre_pieces(short))
    assert valid.sum() == 6 and np.allclose(ck[valid > 0, 1], 0.5)


def test_speed_target_is_top_class_on_a_clear_straight_and_slows_for_obstacles_and_curves():
    doc = _doc([([0, 0, 0, 0.0], [0.5, 30.0], "LANEFOLLOW")])
    t = frame_targets(doc)
    assert t["speed"] == pytest.approx(8.0) and t["speed_label"].tolist() == [0, 0, 0, 1]
    # a drum 12 m ahead on the path (LiDAR frame), tagged as a device (6)
    pts = np.array([[12.0 - 1.6, 0.2 * k, 0.8 - 1.7, 0.5] for k in range(-3, 4)], np.float32)
    tags = np.full(len(pts), 6, np.uint8)
    v = obstacle_speed(pts, tags, np.array([[0.0, 0.0], [30.0, 0.0]]))
    assert v == pytest.approx(math.sqrt(2 * 2.0 * (12.0 - 2.45 - 3.0)), rel=0.05)
    t = frame_targets(doc, pts, tags)
    assert float(t["speed_label"] @ np.array(SPEED_CLASSES)) == pytest.approx(t["speed"], abs=1e-5)
    assert 5.0 < t["speed"] < 8.0
    # the same returns off the path do not count; road returns (tag 1) never do
    assert obstacle_speed(pts + np.array([0, 4.0, 0, 0], np.float32), tags, np.array([[0, 0.0], [30, 0]])) == 8.0
    assert obstacle_speed(pts, np.ones(len(pts), np.uint8), np.array([[0, 0.0], [30, 0]])) == 8.0
    curve = _doc([([0, 0.02, 0, 0.0], [0.5, 30.0], "LANEFOLLOW")])  # radius ~25 m at the start
    assert frame_targets(curve)["speed"] < 8.0
    assert two_hot(3.5).tolist() == pytest.approx([0, 0.5, 0.5, 0])


def test_pid_has_transfusers_window_integral_and_derivative():
    pid = PIDController(1.0, 0.5, 2.0, n=4)
    assert pid.step(1.0) == pytest.approx(1.0 + 0.5 * 0.25 + 2.0 * 1.0)
    assert pid.step(1.0) == pytest.approx(1.0 + 0.5 * 0.5 + 0.0)
    for _ in range(4):
        out = pid.step(0.2)
    assert out == pytest.approx(0.2 + 0.5 * 0.2)


def test_tfpp_controller_steers_towards_the_path_and_tracks_the_expected_speed():
    c = TFPPController()
    right = np.column_stack([2.5 * np.arange(1, 11), 0.1 * 2.5 * np.arange(1, 11)])
    assert c.steer(right, 5.0) > 0
    c = TFPPController()
    assert c.steer(right * np.array([1, -1]), 5.0) < 0
    c = TFPPController()
    assert c.steer(np.column_stack([2.5 * np.arange(1, 11), np.zeros(10)]), 5.0) == pytest.approx(0.0)
    assert TFPPController.lookahead(0.0) == TFPPController.LOOKAHEAD_MIN
    assert TFPPController.lookahead(100.0) == TFPPController.LOOKAHEAD_MAX
    c = TFPPController()
    th, br = c.longitudinal(8.0, 2.0)
    assert th == pytest.approx(TFPPController.MAX_THROTTLE) and br == 0
    assert c.longitudinal(0.2, 3.0) == (0.0, 1.0)  # stop class
    assert c.longitudinal(5.0, 5.8) == (0.0, 1.0)  # more than 1.1x over the target
    th, br = TFPPController().longitudinal(5.0, 5.0)
    assert th == 0.0 and br == 0.0


def test_tfpp_controller_follows_a_true_path_in_the_simulator():
    import wzbench.sim as sim
    from wzbench.api import route_option, world_to_ego
    from wzbench.control import Control
    from wzbench.geometry import cumulative_length
    from wzbench.scenarios.layout_io import load_layout
    from pathlib import Path

    lay = load_layout(sorted((Path(__file__).resolve().parents[1] / "scenarios" / "layouts").glob("*.json"))[0])
    world = sim.compile(lay, 0, traffic=False)
    pts = np.asarray(route_option(lay).points)[:, :2]
    s = cumulative_length(pts)
    c = TFPPController()
    worst = 0.0
    for t in range(400):
        e = world.ego
        i = int(np.argmin(np.hypot(pts[:, 0] - e.x, pts[:, 1] - e.y)))
        want = s[i] + CHECKPOINT_SPACING * np.arange(1, 11)
        ck = np.column_stack([np.interp(want, s, pts[:, 0]), np.interp(want, s, pts[:, 1])])
        if t % 2 == 0:
            th, st, br = c.control(world_to_ego(ck, e.x, e.y, e.yaw), 8.0, e.speed)
        world.step(Control(throttle=th, steer=st, brake=br))
        if t > 100:
            worst = max(worst, float(np.min(np.hypot(pts[:, 0] - e.x, pts[:, 1] - e.y))))
    assert worst < 0.8
    assert 7.0 < world.ego.speed < 8.8


SMALL = dict(image_dims=(8, 16, 32, 64), image_depths=(1, 1, 1, 1), bev_dims=(8, 16, 32, 64), bev_depths=(1, 1, 1, 1),
             d_model=32, heads=2, ffn=64, image_width=64, image_height=48, bev_height=64, bev_width=64)


class _Frames(torch.utils.data.Dataset):
    def __len__(self):
        return 4

    def __getitem__(self, i):
        g = torch.Generator().manual_seed(i)
        ck = torch.stack([CHECKPOINT_SPACING * torch.arange(1, 11).float(), torch.full((10,), 0.3 * i)], -1)
        return {"name": f"f{i}", "annotation": {}, "image": torch.rand(3, 48, 64, generator=g),
                "bev": torch.rand(3, 64, 64, generator=g), "path": ck, "path_valid": torch.ones(10),
                "speed": torch.tensor(8.0), "speed_label": torch.tensor([0, 0, 0, 1.0]), "cmd": i % 2}


def test_training_writes_checkpoints_and_resumes(tmp_path):
    from agents.tfpp.train import export_weights, load_model, train

    cfg = TFPPConfig(**SMALL)  # the full-size model trains the same way; small keeps the test fast
    logs = []
    train(cfg, _Frames(), _Frames(), tmp_path, epochs=1, batch_size=2, save_every=1, log=logs.append)
    assert (tmp_path / "last.pt").exists() and (tmp_path / "best.pt").exists()
    train(cfg, _Frames(), _Frames(), tmp_path, epochs=2, batch_size=2, resume=True, log=logs.append)
    ck = torch.load(tmp_path / "last.pt", weights_only=False)
    assert ck["epoch"] == 1 and ck["step"] == 4 and len(ck["history"]) == 2
    assert any("resumed" in m for m in logs)
    export_weights(tmp_path / "best.pt", tmp_path / "w.pt")
    m, _ = load_model(tmp_path / "w.pt")
    assert m.cfg.image_width == 64
    with torch.no_grad():
        out = m(torch.zeros(1, 3, 48, 64), torch.zeros(1, 3, 64, 64), torch.tensor([0]))
        loss, parts = tfpp_loss(out, {k: v[None] for k, v in _Frames()[0].items()
                                      if k in ("path", "path_valid", "speed_label")})
    assert math.isfinite(loss.item()) and set(parts) == {"total", "path_l1", "speed_ce"}
