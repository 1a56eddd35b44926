"""wzbench.api: the contract the loader checks, the one config channel, the old module name, statuses and records."""
from __future__ import annotations

import json

import pytest

import wzbench.agent as old
import wzbench.api as api
from wzbench.api import BaseAgent, resolve_agent
from wzbench.api.config import merge_agent_config, parse_agent_config
from wzbench.api.contract import construct_agent, contract_problem, decision_every
from wzbench.cli import main
from wzbench.errors import InputError
from wzbench.runner.records import RouteRecord
from wzbench.runner.scoring import RECORD_KEYS
from wzbench.runner.status import Failure, Outcome, RouteStatus, is_crashed_text


def test_the_old_module_re_exports_every_api_name():
    for name in api.__all__:
        assert getattr(old, name) is getattr(api, name), name
    assert old.resolve_agent("expert").target == "agents.expert:ExpertAgent"


def test_a_class_without_run_step_is_refused_in_one_line_before_any_route(tmp_path, capsys):
    f = tmp_path / "half.py"
    f.write_text("class Half:\n    def sensors(self):\n        return []\n    def setup(self, plan, config):\n"
                 "        pass\n")
    with pytest.raises(InputError, match=r"not a wzbench agent: class Half has no run_step\(\)"):
        resolve_agent(f"{f}:Half")
    assert main(["run", "--agent", f"{f}:Half", "--route-ids", "0", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run_step" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "out").exists()


def test_contract_problem_names_what_is_missing_or_wrong():
    class NoSetup:
        def sensors(self):
            return []

        def run_step(self, obs, t):
            return None

    class BadHook(BaseAgent):
        check_config = 3

    assert contract_problem(BaseAgent) is None
    assert "setup()" in contract_problem(NoSetup)
    assert "check_config must be callable" in contract_problem(BadHook)
    assert "is not a class" in contract_problem(len)


def test_an_agent_is_built_from_its_one_config_dict():
    seen = {}

    class Configured(BaseAgent):
        @classmethod
        def from_config(cls, config):
            seen.update(config)
            return cls()

    class Plain:
        def __init__(self):
            self.built = True

    assert isinstance(construct_agent(Configured, {"gain": 2}), Configured) and seen == {"gain": 2}
    assert construct_agent(Plain, {"ignored": 1}).built


def test_decision_rate_is_checked():
    class Slow(BaseAgent):
        decision_hz = 10.0

    class Bad(BaseAgent):
        decision_hz = 40.0

    assert decision_every(BaseAgent()) == 1 and decision_every(Slow()) == 2
    with pytest.raises(ValueError, match="decision_hz"):
        decision_every(Bad())


def test_config_order_is_defaults_then_agent_config_then_documented_overrides(capsys):
    class WithEnv:
        CONFIG_ENV = {"weights": "WZBENCH_TEST_WEIGHTS"}

    merged = merge_agent_config(WithEnv, {"weights": "a.pt", "k": 1}, {"weights": "b.pt"}, environ={})
    assert merged == {"weights": "b.pt", "k": 1}
    merged = merge_agent_config(WithEnv, {"weights": "a.pt"}, {"weights": "b.pt"},
                                environ={"WZBENCH_TEST_WEIGHTS": "c.pt"})
    assert merged == {"weights": "c.pt"}
    assert "WZBENCH_TEST_WEIGHTS=c.pt overrides agent config 'weights' (was 'b.pt')" in capsys.readouterr().out
    assert resolve_agent("rules_hull").config({}) == {"grouping": "hull"}
    assert resolve_agent("rules_hull").config({"grouping": "star"}) == {"grouping": "star"}


def test_agent_config_text_inline_or_file(tmp_path):
    f = tmp_path / "c.json"
    f.write_text('{"weights": "w.pt"}')
    assert parse_agent_config(str(f)) == parse_agent_config('{"weights": "w.pt"}') == {"weights": "w.pt"}
    assert parse_agent_config(None) == {}
    with pytest.raises(InputError, match="JSON object"):
        parse_agent_config("[1]")


def test_weights_and_backend_are_config_keys_of_the_learned_agents(tmp_path, monkeypatch):
    for var in ("WZBENCH_BFPP_CAMERA_WEIGHTS", "WZBENCH_BFPP_CAMERA_LIDAR_WEIGHTS", "WZBENCH_BACKEND",
                "WZBENCH_TFPP_WEIGHTS", "WZBENCH_BF_DISTINCT_WEIGHTS"):
        monkeypatch.delenv(var, raising=False)
    missing = str(tmp_path / "none.pt")
    mine = tmp_path / "mine.pt"
    mine.write_bytes(b"weights")
    for name in ("bfpp_cam", "bfpp_lidar", "tfpp_style", "bf_distinct", "bf_integrated"):
        spec = resolve_agent(name)
        spec.check_config(spec.config({}))  # the shipped weights
        with pytest.raises(InputError, match="none.pt"):
            spec.check_config(spec.config({"weights": missing}))
        with pytest.raises(InputError, match="not a config key"):
            spec.check_config(spec.config({"wieghts": missing}))
        assert spec.weights_files(spec.config({"weights": str(mine)})) == [mine]
    for name in ("bfpp_cam", "tfpp_style"):
        spec = resolve_agent(name)
        with pytest.raises(InputError, match="is not one of auto, onnx"):
            spec.check_config(spec.config({"backend": "tensorrt"}))
    monkeypatch.setenv("WZBENCH_BFPP_CAMERA_WEIGHTS", str(mine))  # the documented override, into the same dict
    spec = resolve_agent("bfpp_cam")
    assert spec.config({"weights": missing}) == {"weights": str(mine)}
    assert spec.weights_files(spec.config({})) == [mine]


def test_bfpp_camlidar_is_an_alias_of_bfpp_lidar():
    assert resolve_agent("bfpp_camlidar") == resolve_agent("bfpp_lidar")
    assert "bfpp_camlidar" not in api.REGISTRY and api.ALIASES["bfpp_camlidar"] in api.REGISTRY


def test_the_leaderboard_adapter_takes_its_conf_file_from_the_config(monkeypatch, tmp_path):
    monkeypatch.delenv("WZBENCH_LB_CONFIG", raising=False)
    conf = tmp_path / "conf.json"
    conf.write_text('{"target_speed": 4.5}')
    cls = resolve_agent("leaderboard").load_class()
    adapter = construct_agent(cls, {"path_to_conf_file": str(conf)})
    assert adapter.conf == str(conf) and adapter.agent.config["target_speed"] == 4.5
    assert construct_agent(cls, {}).conf == ""


def test_statuses_round_trip_and_know_a_crash():
    texts = ["Perfect", "Completed", "Failed"] + [f"Failed - {f.value}" for f in Failure] + ["Failed - elsewhere"]
    for text in texts:
        assert RouteStatus.parse(text).text == text
    assert RouteStatus.parse("Failed - Simulation crashed").crashed
    assert not RouteStatus.parse("Failed - Agent crashed").crashed
    assert RouteStatus.parse("Failed - Agent's sensors were invalid").rejected
    assert RouteStatus.of(True, 0, None).outcome is Outcome.PERFECT
    assert RouteStatus.of(True, 2, None).outcome is Outcome.COMPLETED
    assert RouteStatus.of(False, 0, Failure.BLOCKED).text == "Failed - Agent got blocked"
    assert is_crashed_text("Failed - Simulation crashed") and not is_crashed_text("whatever")
    with pytest.raises(ValueError):
        RouteStatus.parse("Crashed")


def test_a_route_record_writes_bench2drives_keys_first_and_stays_json():
    rec = RouteRecord(route_id=7, repetition=1, scenario_name="WorkZone_2", weather_id="clear_day", town="town01",
                      infractions={"collisions_layout": ["hit"]}, rc=40.0, outside_pct=0.0, target_reached=False,
                      failure=Failure.DEVIATED, route_length=300.0, duration_game=12.0, duration_system=1.5,
                      trajectory_hash="abc")
    doc = rec.to_b2d()
    assert tuple(doc)[:len(RECORD_KEYS)] == RECORD_KEYS and "bench2drive" not in doc
    assert doc["route_id"] == "RouteScenario_7_rep1" and doc["status"] == "Failed - Agent deviated from the route"
    assert doc["scores"]["score_penalty"] == 0.65 and doc["num_infractions"] == 1
    assert json.loads(json.dumps(doc)) == doc
