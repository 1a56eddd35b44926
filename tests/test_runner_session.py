"""wzbench.runner.session.AgentSession and wzbench.runner.episode.Episode: the one closed loop, piece by piece."""
from __future__ import annotations

import pytest

from tests.sim_fixtures import closure_layout
from wzbench.api import resolve_agent
from wzbench.control import Control
from wzbench.runner.episode import Episode
from wzbench.runner.session import AgentSession, EpisodeFault, route_config
from wzbench.runner.status import Failure

AGENTS = '''
from wzbench.api import BaseAgent
from wzbench.control import Control


class Counting(BaseAgent):
    decision_hz = 10.0
    built_with = None

    @classmethod
    def from_config(cls, config):
        agent = cls()
        agent.built_with = dict(config)
        return agent

    def setup(self, plan, config):
        super().setup(plan, config)
        self.calls = 0

    def run_step(self, obs, timestamp):
        self.calls += 1
        return Control(throttle=0.5 if self.calls % 2 else 0.2)


class SetupRaises(Counting):
    def setup(self, plan, config):
        raise RuntimeError("no map")


class BadSensors(Counting):
    def sensors(self):
        return [{"type": "sensor.other.gnss", "id": "a"}, {"type": "sensor.other.gnss", "id": "a"}]


class ReturnsNone(Counting):
    def run_step(self, obs, timestamp):
        return None


class DestroyRaises(Counting):
    def destroy(self):
        raise OSError("busy")
'''


@pytest.fixture(scope="module")
def agents_file(tmp_path_factory):
    f = tmp_path_factory.mktemp("agents") / "agents.py"
    f.write_text(AGENTS)
    return f


def session(agents_file, name, **config):
    return AgentSession(resolve_agent(f"{agents_file}:{name}"), route_config(config, 3, 7, "clear_day"),
                        setup_timeout=30.0, step_timeout=5.0)


def test_the_agent_is_built_from_its_config_and_asked_at_its_decision_rate(agents_file):
    episode = Episode(closure_layout(n_traffic=0), 3, "clear_day")
    with session(agents_file, "Counting", gain=2) as s:
        s.open(episode.plan, episode.world, episode.layout, "clear_day", 3)
        assert s.agent.built_with == {"gain": 2, "seed": 3, "route_id": 7, "weather_id": "clear_day"}
        assert s.agent.config == s.agent.built_with and s.every == 2 and s.track == "SENSORS"
        controls = []
        for _ in range(10):
            controls.append(s.step(episode.tick).throttle)
            episode.step(s.control)
        assert s.agent.calls == 5 and s.timing()["decisions"] == 5
        assert controls == [0.5, 0.5, 0.2, 0.2, 0.5, 0.5, 0.2, 0.2, 0.5, 0.5]  # held between decisions
        assert s.close() == [] and s.agent is None
    assert episode.tick == 10 and not episode.done and len(episode.trajectory_hash()) == 64


@pytest.mark.parametrize("name,reason,text", [
    ("SetupRaises", Failure.AGENT_SETUP, "RuntimeError: no map"),
    ("BadSensors", Failure.SENSORS_INVALID, "duplicate id"),
])
def test_set_up_faults_are_the_agents(agents_file, name, reason, text):
    episode = Episode(closure_layout(n_traffic=0), 0, "clear_day")
    with session(agents_file, name) as s, pytest.raises(EpisodeFault) as err:
        s.open(episode.plan, episode.world, episode.layout, "clear_day", 0)
    assert err.value.reason is reason and text in err.value.fault


def test_a_step_that_returns_no_control_is_agent_crashed_and_destroy_problems_are_notes(agents_file):
    episode = Episode(closure_layout(n_traffic=0), 0, "clear_day")
    with session(agents_file, "ReturnsNone") as s:
        s.open(episode.plan, episode.world, episode.layout, "clear_day", 0)
        with pytest.raises(EpisodeFault) as err:
            s.step(0)
        assert err.value.reason is Failure.AGENT_CRASHED and "must return wzbench.control.Control" in err.value.fault
    with session(agents_file, "DestroyRaises") as s:
        s.open(episode.plan, episode.world, episode.layout, "clear_day", 0)
        (note,) = s.close()
        assert note.startswith("destroy(): OSError: busy at agents.py:")


def test_episode_abort_ends_it_with_the_reason():
    episode = Episode(closure_layout(n_traffic=0), 0, "clear_day", tick_cap=5)
    for _ in range(5):
        episode.step(Control(throttle=0.3))
    assert episode.done and episode.failure is Failure.TICK_RUNTIME
    other = Episode(closure_layout(n_traffic=0), 0, "clear_day")
    other.abort(Failure.SIM_CRASHED)
    assert other.done and other.failure is Failure.SIM_CRASHED and not other.completed
