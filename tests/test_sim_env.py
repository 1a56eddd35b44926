"""gymnasium env wzbench/WorkZone-v0: registration, check_env, observation / action types, faults."""
import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import wzbench  # noqa: F401  (registers the env)
from tests.sim_fixtures import closure_layout
from wzbench.envs import WorkZoneEnv, resolve_layout
from wzbench.errors import AgentFault, InputError


def test_registered_and_makes():
    assert "wzbench/WorkZone-v0" in gymnasium.registry
    env = gymnasium.make("wzbench/WorkZone-v0", config={"layout": closure_layout()})
    obs, info = env.reset(seed=1)
    assert obs.shape == (18, 7) and info["tick"] == 0
    env.close()


@pytest.mark.parametrize("obs_type,act_type", [("Kinematics", "ContinuousAction"), ("TopDownImage", "Control")])
def test_check_env_passes(obs_type, act_type):
    env = WorkZoneEnv({"layout": closure_layout(), "observation": {"type": obs_type, "width": 64, "height": 48},
                       "action": {"type": act_type}, "max_ticks": 50})
    check_env(env, skip_render_check=True)


def test_progress_reward_and_observation_frame():
    env = WorkZoneEnv({"layout": closure_layout(n_traffic=0)})
    obs, _ = env.reset(seed=0)
    assert obs[1, 1] > 5.0 and abs(obs[1, 2]) < 1.0  # the route point 10 m ahead is ahead in the ego frame
    total = 0.0
    for _ in range(100):
        obs, r, term, trunc, info = env.step(np.array([0.6, 0.0], dtype=np.float32))
        total += r
    assert total > 1.0 and info["route_completion"] > 1.0 and obs[0, 3] > 5.0


def test_nan_action_is_an_agent_fault_and_leaves_the_world_intact():
    env = WorkZoneEnv({"layout": closure_layout(n_traffic=0)})
    env.reset(seed=0)
    env.step(np.array([0.5, 0.0]))
    h = env.world.state_hash()
    with pytest.raises(AgentFault):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(AgentFault):
        env.step(np.array([0.2, np.inf]))
    assert env.world.state_hash() == h


def test_rgb_render_and_bad_config():
    env = WorkZoneEnv({"layout": closure_layout(), "render": {"width": 80, "height": 60}}, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (60, 80, 3) and img.dtype == np.uint8 and img.std() > 5
    with pytest.raises(InputError, match="observation.type"):
        WorkZoneEnv({"layout": closure_layout(), "observation": {"type": "Lidar"}})
    with pytest.raises(InputError, match="layout"):
        resolve_layout("no_such_layout_id")


def test_check_env_passes_with_the_benchmarks_sensor_rig():
    rig = [{"type": "sensor.camera.rgb", "id": "cam", "x": 1.6, "z": 1.7, "width": 64, "height": 48, "fov": 90.0},
           {"type": "sensor.lidar.ray_cast", "id": "lidar", "z": 1.7, "channels": 16, "points_per_sweep": 2048},
           {"type": "sensor.other.gnss", "id": "gnss"}, {"type": "sensor.other.imu", "id": "imu"},
           {"type": "sensor.speedometer", "id": "speed"}]
    env = WorkZoneEnv({"layout": closure_layout(), "observation": {"type": "Sensors", "sensors": rig},
                       "max_ticks": 30})
    assert isinstance(env.observation_space, gymnasium.spaces.Dict)
    assert env.observation_space["cam"].shape == (48, 64, 4) and env.observation_space["lidar"].shape == (2048, 4)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs["cam"].std() > 1 and (np.abs(obs["lidar"]).sum(axis=1) > 0).sum() > 100
    env.close()
    radar = [{"type": "sensor.other.radar", "id": "r"}]
    with pytest.raises(InputError, match="observation.sensors"):
        WorkZoneEnv({"layout": closure_layout(), "observation": {"type": "Sensors", "sensors": radar}})
    assert WorkZoneEnv({"layout": closure_layout(), "observation": {"type": "Sensors"}}).observation_space[
        "rgb_front"].shape == (108, 192, 4)  # the default: the benchmark's sensor agents' rig


REPLAY_AGENT = '''
from wzbench.api import BaseAgent
from wzbench.control import Control


class Scripted(BaseAgent):
    """Throttle, then a slow right turn after `turn_at` ticks: drifts off the route unless turn_at is large."""

    def setup(self, plan, config):
        self.turn_at = int(config.get("turn_at", 10 ** 9))
        self.tick = 0

    def run_step(self, obs, timestamp):
        self.tick += 1
        return Control(throttle=0.7, steer=0.04 if self.tick > self.turn_at else 0.0)
'''


@pytest.mark.parametrize("turn_at", [20, None])
def test_the_env_ends_a_drive_as_the_benchmark_does(tmp_path, turn_at):
    """200 ticks of the same controls on the same route through `wzbench run` and through the env: the same
    termination tick, failure, route completion and trajectory hash."""
    from wzbench.runner.episode import run_route
    from wzbench.runner.run import RunOptions, build_schedule
    from wzbench.api import resolve_agent

    f = tmp_path / "scripted.py"
    f.write_text(REPLAY_AGENT)
    config = {"turn_at": turn_at} if turn_at is not None else {}
    spec = resolve_agent(f"{f}:Scripted")
    opts = RunOptions(agent=f"{f}:Scripted", route_ids="0", tick_cap=200,
                      agent_config=__import__("json").dumps(config))
    (task,), _ = build_schedule(opts, spec)
    record, _ = run_route(task)

    env = WorkZoneEnv({"layout": task.layout_path, "weather": task.weather_id, "max_ticks": 200,
                       "action": {"type": "Control"}})
    env.reset(seed=task.seed)
    steps, terminated, truncated, info = 0, False, False, {}
    while not (terminated or truncated):
        steer = 0.04 if turn_at is not None and steps + 1 > turn_at else 0.0
        _, _, terminated, truncated, info = env.step(np.array([0.7, steer, 0.0]))
        steps += 1
    assert steps == record["ticks"] <= 200
    assert info["route_completion"] == record["scores"]["score_route"]
    expected = record["status"].removeprefix("Failed - ")
    assert info["failure"] == (None if record["status"] in ("Perfect", "Completed") else expected)
    assert truncated == (expected == "TickRuntime") and terminated != truncated
    assert env.episode.trajectory_hash() == record["trajectory_hash"]
    if turn_at is not None:  # the drift leaves the route: the benchmark's deviation ends both
        assert info["failure"] == "Agent deviated from the route" and steps < 200
