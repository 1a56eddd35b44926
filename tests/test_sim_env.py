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
