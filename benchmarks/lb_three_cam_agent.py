"""A Leaderboard 2.0 agent with a Bench2Drive-sized suite, for benchmarks/agent_latency.py: three 800x600 cameras
(front, +-60 deg), a LiDAR, a radar, GNSS, IMU and speedometer; it drives as agents/examples/lb_example_agent.py.
Run as any leaderboard agent: ``wzbench run --agent benchmarks/lb_three_cam_agent.py``."""
from agents.examples.lb_example_agent import ExampleLeaderboardAgent


def get_entry_point():
    return "ThreeCameraAgent"


class ThreeCameraAgent(ExampleLeaderboardAgent):
    def sensors(self):
        cams = [{"type": "sensor.camera.rgb", "x": 0.7, "y": y, "z": 1.6, "roll": 0.0, "pitch": 0.0, "yaw": yaw,
                 "width": 800, "height": 600, "fov": 100, "id": cid}
                for cid, y, yaw in (("rgb", 0.0, 0.0), ("rgb_left", -0.4, -60.0), ("rgb_right", 0.4, 60.0))]
        rest = [s for s in super().sensors() if s["type"] != "sensor.camera.rgb"]
        radar = {"type": "sensor.other.radar", "x": 2.0, "y": 0.0, "z": 1.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
                 "horizontal_fov": 30.0, "vertical_fov": 30.0, "id": "radar"}
        return cams + rest + [radar]
