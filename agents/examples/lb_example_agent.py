"""A small CARLA-free leaderboard-style agent: proves the adapter end to end (agents/leaderboard.py).

Written exactly as a leaderboard agent is: `get_entry_point()`, a subclass of
`leaderboard.autoagents.autonomous_agent.AutonomousAgent`, `setup(path_to_conf_file)`, `sensors()` dicts,
`set_global_plan` (inherited), `run_step(input_data, timestamp)` returning a `carla.VehicleControl`, `destroy()`.
Inside wzbench `leaderboard` resolves to the stand-ins of wzbench.lbcompat and `carla` to the real package
(or a stand-in without it).

Driving: GNSS + compass localisation with the TransFuser route planner's metres-per-degree scale, the next
global-plan point not yet reached (7.5 m), a TransFuser-style angle PID, a constant target speed and an
emergency stop on LiDAR returns in the lane ahead. It sees only the global plan (50 m points), so it cuts
corners and knows nothing of the work zone: a plumbing check, not a baseline.
"""
import json
import math
from collections import deque

import carla
import numpy as np
from leaderboard.autoagents.autonomous_agent import AutonomousAgent, Track

from agents.navigation.local_planner import RoadOption

LIDAR_Z = 2.5


def get_entry_point():
    return "ExampleLeaderboardAgent"


class ExampleLeaderboardAgent(AutonomousAgent):
    def setup(self, path_to_conf_file):
        self.track = Track.SENSORS
        self.config = {"target_speed": 6.0, "camera_width": 256, "camera_height": 144}
        if path_to_conf_file:
            with open(path_to_conf_file) as f:
                self.config.update(json.load(f))
        self.route = None
        self.errors = deque([0.0] * 20, maxlen=20)
        self.steps = 0
        self.seen = {}

    def sensors(self):
        return [
            {"type": "sensor.camera.rgb", "x": 1.3, "y": 0.0, "z": 2.3, "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
             "width": self.config["camera_width"], "height": self.config["camera_height"], "fov": 110, "id": "rgb"},
            {"type": "sensor.lidar.ray_cast", "x": 0.0, "y": 0.0, "z": LIDAR_Z, "roll": 0.0, "pitch": 0.0,
             "yaw": 0.0, "id": "lidar", "channels": 32, "range": 50, "upper_fov": 10, "lower_fov": -30,
             "points_per_second": 163840, "rotation_frequency": 20},
            {"type": "sensor.other.imu", "x": 0.0, "y": 0.0, "z": 0.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
             "sensor_tick": 0.05, "id": "imu"},
            {"type": "sensor.other.gnss", "x": 0.0, "y": 0.0, "z": 0.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
             "sensor_tick": 0.01, "id": "gps"},
            {"type": "sensor.speedometer", "reading_frequency": 20, "id": "speed"},
        ]

    @staticmethod
    def _gps_to_xy(lat, lon):
        # TransFuser's RoutePlanner scale (metres per degree); CARLA's y grows southwards
        return np.array([lon * 111319.490945, -lat * 111324.60662786])

    def run_step(self, input_data, timestamp):
        self.steps += 1
        _, rgb = input_data["rgb"]
        _, lidar = input_data["lidar"]
        _, gps = input_data["gps"]
        _, imu = input_data["imu"]
        speed = float(input_data["speed"][1]["speed"])
        self.seen = {"rgb": tuple(rgb.shape), "lidar": tuple(lidar.shape), "imu": len(imu)}
        if self.route is None:
            self.route = [(self._gps_to_xy(g["lat"], g["lon"]), cmd) for g, cmd in self._global_plan]
        pos = self._gps_to_xy(gps[0], gps[1])
        compass = float(imu[-1])
        yaw = compass - math.pi / 2
        while len(self.route) > 1:
            d = self.route[0][0] - pos
            ahead = d[0] * math.cos(yaw) + d[1] * math.sin(yaw)
            if np.linalg.norm(d) < 7.5 or ahead < 0:
                self.route.pop(0)
            else:
                break
        target, command = self.route[0]
        assert isinstance(command, RoadOption)
        d = target - pos
        local_x = d[0] * math.cos(yaw) + d[1] * math.sin(yaw)
        local_y = -d[0] * math.sin(yaw) + d[1] * math.cos(yaw)
        angle = math.atan2(local_y, max(local_x, 1e-3)) / (math.pi / 2)
        self.errors.append(angle)
        steer = 1.25 * angle + 0.75 * float(np.mean(self.errors)) + 0.3 * (self.errors[-1] - self.errors[-2])
        # emergency stop: returns 0.3-2.5 m above the road, in the lane, 2-12 m ahead
        p = np.asarray(lidar)
        h = p[:, 2] + LIDAR_Z
        blocked = np.count_nonzero((h > 0.3) & (h < 2.5) & (p[:, 0] > 2.0) & (p[:, 0] < 12.0)
                                   & (np.abs(p[:, 1]) < 1.3)) >= 5
        target_speed = 0.0 if blocked else float(self.config["target_speed"])
        delta = target_speed - speed
        throttle = float(np.clip(0.5 * delta, 0.0, 0.75))
        brake = 1.0 if (target_speed < 0.4 and speed > 0.1) or delta < -1.0 else 0.0
        return carla.VehicleControl(throttle=throttle if brake == 0 else 0.0, steer=float(np.clip(steer, -1, 1)),
                                    brake=brake)

    def destroy(self):
        self.route = None
