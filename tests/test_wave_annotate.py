"""WAVE annotations: schema, ranges, occlusion filter (analytic and depth image), forks, anchors, replay."""
from __future__ import annotations

import math

import numpy as np
import pytest

from wzbench import geometry as G
from wzbench.wave import schema as S
from wzbench.wave.anchors import ANCHORS_X, N_ANCHORS, targets_from_annotation
from wzbench.wave.annotate import SceneGeometry, Visibility, annotate, to_ego
from wzbench.pinhole import PinholeCamera
from wzbench.wave.generate import training_layout
from wzbench.wave.replay import LATERAL_MAX, replay_poses

CAM = PinholeCamera(192, 108)


@pytest.fixture(scope="module")
def detour():
    return training_layout("town01", 0, ("jersey_barrier",), 0)


@pytest.fixture(scope="module")
def fork():
    from wzbench.wave.generate import town_families

    k = town_families("town01").index("fork")
    return training_layout("town01", k, ("traffic_cone",), 0)


def pose_at(layout, option=0, station=60.0, lateral=0.0, dyaw=0.0):
    pts = G.resample(layout.trajectory_options[option].points, 1.0)
    i = int(station)
    d = pts[i + 1] - pts[i]
    yaw = math.atan2(d[1], d[0])
    return (pts[i, 0] - lateral * math.sin(yaw), pts[i, 1] + lateral * math.cos(yaw), yaw + dyaw)


def test_annotation_schema_and_ranges(detour):
    scene = SceneGeometry.from_layout(detour)
    opt = detour.trajectory_options[0]
    n_wz = 0
    for station in range(20, int(detour.route.length) - 40, 25):
        doc = annotate(scene, pose_at(detour, 0, station), CAM, opt.option_id,
                       metadata={"frame_id": 0, "workzone_scenario_number": "t", "Time": "day", "Rain": "no_rain",
                                 "Work_zone_object": detour.device_type}, image_name="x.png")
        assert S.validate_annotation(doc) == []
        kinds = [b["boundary_type"] for b in doc["boundaries"]]
        assert kinds.count(S.TRAJECTORY) == 1 and kinds.count(S.LANE) >= 2
        n_wz += kinds.count(S.WORKZONE)
        for b in doc["boundaries"]:
            x0, x1, ylim = S.RANGES[b["boundary_type"]]
            assert x0 - 1e-6 <= b["y_range"][0] <= b["y_range"][1] <= x1 + 1e-6
            x = np.linspace(*b["y_range"], 20)
            assert np.all(np.abs(S.poly_eval(b["coefficients"], x)) < ylim + 0.5)
            assert len(b["anchors"]["y"]) == N_ANCHORS
        traj = next(b for b in doc["boundaries"] if b["boundary_type"] == S.TRAJECTORY)
        assert traj["y_range"][0] < 1.0 and traj["y_range"][1] > 28.0
        assert abs(traj["coefficients"][3]) < 0.3  # the ego sits on the option
    assert n_wz > 0


def test_cubic_fits_follow_the_world_geometry(detour):
    scene = SceneGeometry.from_layout(detour)
    pose = pose_at(detour, 0, 80.0, lateral=0.6, dyaw=math.radians(3))
    doc = annotate(scene, pose, CAM, detour.trajectory_options[0].option_id)
    lane_pts = [to_ego(ch.points, pose) for ch in scene.lanes]
    for b in doc["boundaries"]:
        if b["boundary_type"] != S.LANE:
            continue
        x = np.linspace(*b["y_range"], 15)
        y = S.poly_eval(b["coefficients"], x)
        # every sampled point lies within 0.3 m of some painted line
        best = np.min([G.project_points(p, np.column_stack([x, y]))[0] for p in lane_pts if len(p) > 1], axis=0)
        assert best.max() < 0.3


def test_visibility_analytic_box_hides_points_behind_it():
    boxes = np.array([[12.0, 0.0, 0.0, 2.0, 2.0, 2.5]])  # a 2.5 m tall box 12 m ahead
    vis = Visibility(CAM, boxes)
    xy = np.array([[25.0, 0.0], [8.0, 0.0], [25.0, 12.0], [-5.0, 0.0]])
    inimg, hidden = vis(xy)
    assert hidden.tolist() == [True, False, False, False]
    assert inimg.tolist() == [True, True, True, False]  # behind the camera is not in the image


def test_visibility_own_device_is_not_an_occluder():
    boxes = np.array([[20.0, 3.0, 0.0, 3.81, 0.61, 0.81]])  # a jersey barrier
    vis = Visibility(CAM, boxes)
    _, hidden_ground = vis(np.array([[20.0, 3.0]]), False)
    _, hidden_dev = vis(np.array([[20.0, 3.0]]), True)
    assert hidden_ground[0] and not hidden_dev[0]


def ground_depth(cam: PinholeCamera) -> np.ndarray:
    """z-depth image of the flat ground (sky far away)."""
    f, r, u = cam.axes()
    vv, uu = np.mgrid[0:cam.height, 0:cam.width] + 0.5
    dirs = f[None, None] + ((uu - cam.cx) / cam.fx)[..., None] * r + (-(vv - cam.cy) / cam.fx)[..., None] * u
    t = np.where(dirs[..., 2] < -1e-6, -cam.z / np.minimum(dirs[..., 2], -1e-6), 1e4)
    return t.astype(np.float32)  # dirs has unit forward component, so t is the z-depth


def test_visibility_from_depth_image_025_rule():
    depth = ground_depth(CAM)
    xy = np.array([[10.0, 0.0], [30.0, -3.0], [15.0, 4.0]])
    vis = Visibility(CAM, np.zeros((0, 6)), depth)
    inimg, hidden = vis(xy)
    assert inimg.all() and not hidden.any()
    u, v, _ = CAM.project(np.column_stack([xy, np.zeros(3)]))
    d2 = depth.copy()
    ui, vi = int(u[1]), int(v[1])
    d2[vi - 3:vi + 4, ui - 3:ui + 4] = 12.0  # something 12 m away in front of the 30 m point
    _, hidden = Visibility(CAM, np.zeros((0, 6)), d2)(xy)
    assert hidden.tolist() == [False, True, False]


def test_annotation_drops_lane_points_behind_a_work_vehicle(detour):
    scene = SceneGeometry.from_layout(detour)
    pose = pose_at(detour, 0, 40.0)
    base = annotate(scene, pose, CAM, detour.trajectory_options[0].option_id)
    # a tall truck straddling the ego's lane 10 m ahead
    c, s = math.cos(pose[2]), math.sin(pose[2])
    truck = np.array([[pose[0] + 10 * c, pose[1] + 10 * s, pose[2], 8.0, 4.0, 3.5]])
    occl = annotate(scene, pose, CAM, detour.trajectory_options[0].option_id, traffic_boxes=truck)
    vis_base = sum(sum(b["anchors"]["vis"]) for b in base["boundaries"] if b["boundary_type"] == S.LANE)
    vis_occl = sum(sum(b["anchors"]["vis"]) for b in occl["boundaries"] if b["boundary_type"] == S.LANE)
    assert vis_occl < vis_base


def test_fork_frames_carry_two_centre_lines_with_commands(fork):
    scene = SceneGeometry.from_layout(fork)
    split = fork.params["extra"]["split_station"] if "extra" in fork.params else None
    opts = {o.option_id: o for o in fork.trajectory_options}
    assert set(opts) == {"left", "right"}
    found = None
    pts = G.resample(opts["left"].points, 1.0)
    for station in range(5, len(pts) - 40, 3):
        doc = annotate(scene, pose_at(fork, 0, station), CAM, "left")
        trajs = [b for b in doc["boundaries"] if b["boundary_type"] == S.TRAJECTORY]
        if len(trajs) == 2:
            found = (station, doc, trajs)
            break
    assert found is not None, f"no two-option frame (split {split})"
    _, doc, trajs = found
    assert sorted(b["command"] for b in trajs) == ["LEFT", "RIGHT"]
    assert doc["metadata"]["route_command"] == "LEFT"
    left = next(b for b in trajs if b["command"] == "LEFT")
    right = next(b for b in trajs if b["command"] == "RIGHT")
    x = min(left["y_range"][1], right["y_range"][1])
    assert S.poly_eval(left["coefficients"], x) < S.poly_eval(right["coefficients"], x)
    # far past the split only the replayed branch remains
    doc = annotate(scene, pose_at(fork, 0, len(pts) - 45), CAM, "left")
    trajs = [b for b in doc["boundaries"] if b["boundary_type"] == S.TRAJECTORY]
    assert len(trajs) == 1 and trajs[0]["command"] == "LEFT"


def test_anchor_targets(detour):
    scene = SceneGeometry.from_layout(detour)
    doc = annotate(scene, pose_at(detour, 0, 70.0), CAM, detour.trajectory_options[0].option_id)
    for b in doc["boundaries"]:
        y = np.array(b["anchors"]["y"])
        vis = np.array(b["anchors"]["vis"], bool)
        inr = (ANCHORS_X >= b["y_range"][0]) & (ANCHORS_X <= b["y_range"][1])
        assert not (vis & ~inr).any()
        assert np.allclose(y[inr], S.poly_eval(b["coefficients"], ANCHORS_X[inr]), atol=1e-3)
    t = targets_from_annotation(doc)
    assert set(t) == {"lane", "workzone", "trajectory"}
    assert t["trajectory"]["y"].shape == (1, N_ANCHORS) and t["lane"]["range"].shape[1] == 2
    assert ANCHORS_X[0] == pytest.approx(1.5) and ANCHORS_X[-1] == pytest.approx(100.0) and len(ANCHORS_X) == 38


def test_replay_is_seeded_and_bounded(detour):
    opt = detour.trajectory_options[0]
    a = replay_poses(opt.points, np.random.default_rng(5), 13.4)
    b = replay_poses(opt.points, np.random.default_rng(5), 13.4)
    c = replay_poses(opt.points, np.random.default_rng(6), 13.4)
    assert a == b and a != c and len(a) > 10
    lat = np.array([p.lateral for p in a])
    assert np.abs(lat).max() <= LATERAL_MAX + 1e-9 and lat.std() > 0.05
    st = np.array([p.station for p in a])
    assert np.all(np.diff(st) > 0)


def test_fit_cubic_exact_for_cubic_data():
    x = np.linspace(0, 80, 40)
    y = 1e-5 * x**3 - 2e-3 * x**2 + 0.05 * x - 1.7
    assert np.allclose(S.fit_cubic(x, y), [1e-5, -2e-3, 0.05, -1.7], atol=1e-8)
    assert S.fit_cubic(np.array([0.0, 10.0]), np.array([1.0, 2.0]))[:2] == [0.0, 0.0]


def test_conditions_map_to_the_paper_weather():
    assert len(S.CONDITIONS) == 9
    w = S.condition_weather("night_heavy_rain")
    assert w["sun_altitude_angle"] == -25 and w["precipitation"] == 90 and w["wetness"] == 90
    w = S.condition_weather("dusk_medium_rain")
    assert w["sun_altitude_angle"] == 10 and (w["precipitation"], w["precipitation_deposits"], w["cloudiness"]) == (50, 40, 70)
    assert S.condition_weather("day_no_rain")["cloudiness"] == 10
