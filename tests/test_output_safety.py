"""The judge's own input and output: no write through a link planted in --out, result files 0644, the lock removed
at the end, layout links kept inside their folder, a record for another route, bad decision rates, agent files
that exit at import, a cut results.json, a full disk and unknown config keys of the path agents."""
import errno
import json
import math
import os
import stat
from pathlib import Path

import pytest

from wzbench.cli import main
from wzbench.errors import InputError
from wzbench.runner import results as results_mod
from wzbench.runner import run as run_mod
from wzbench.runner.outdir import LOCK_NAME, OutDirLock
from wzbench.runner.results import without_wall_clock
from wzbench.runner.run import RunOptions, run_benchmark
from wzbench.scenarios.layout_io import LinkRefused, atomic_write_text
from wzbench.scenarios.routes_xml import load_routes

ROOT = Path(__file__).resolve().parents[1]
ROUTES = str(ROOT / "scenarios" / "workzoneplan228.xml")
SAVE_NAME = "RouteScenario_0_rep0_town01_WorkZone_0"  # route 0's per-route folder
KEY = "RouteScenario_0_rep0"


def run(out, route_ids="0", **kw):
    opts = RunOptions(agent=kw.pop("agent", "expert"), routes=ROUTES, out=str(out), route_ids=route_ids, workers=0,
                      progress=False, **kw)
    summary, code = run_benchmark(opts)
    doc = json.loads((Path(out) / "results.json").read_text())
    return {r["route_id"]: r for r in doc["_checkpoint"]["records"]}, code


def call(capsys, *args):
    """`wzbench run ARGS` in this process: (exit code, stdout, the `wzbench: error:` lines of stderr)."""
    code = main(["run", "--routes", ROUTES, "--workers", "0", "--no-progress", *map(str, args)])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err, cap.err
    return code, cap.out, [ln for ln in cap.err.splitlines() if ln.startswith("wzbench: error:")]


def one_error(capsys, *args) -> str:
    code, _out, errors = call(capsys, *args)
    assert code == 2 and len(errors) == 1, errors
    return errors[0]


def file_mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


# ----------------------------------------------------------------------------------------- output folder
def test_result_files_are_0644_and_the_lock_is_gone_after_the_run(tmp_path, umask_022):
    recs, code = run(tmp_path)
    assert code == 0 and recs[KEY]["save_name"] == SAVE_NAME
    for name in ("results.json", "routes.csv", "wzbench/summary.json", "wzbench/results.prev.json",
                 f"{SAVE_NAME}/metric_info.json"):
        assert file_mode(tmp_path / name) == 0o644, name
    assert not (tmp_path / LOCK_NAME).exists()
    assert not list(tmp_path.rglob("*.tmp"))


@pytest.mark.parametrize("name", [LOCK_NAME, "results.json", "routes.csv", "wzbench/summary.json"])
def test_a_link_planted_for_a_top_level_file_is_refused_before_any_route(capsys, tmp_path, name):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    out = tmp_path / "out"
    (out / name).parent.mkdir(parents=True, exist_ok=True)
    (out / name).symlink_to(victim)
    line = one_error(capsys, "--agent", "expert", "--route-ids", "0", "--out", out)
    assert str(out / name) in line and "symbolic link" in line
    assert victim.read_text() == "keep me"
    assert not (out / SAVE_NAME).exists()  # no route ran


def test_a_linked_wzbench_folder_is_refused_and_nothing_lands_in_its_target(capsys, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "wzbench").symlink_to(elsewhere, target_is_directory=True)
    line = one_error(capsys, "--agent", "expert", "--route-ids", "0", "--out", out)
    assert str(out / "wzbench") in line and "symbolic link" in line
    assert list(elsewhere.iterdir()) == [] and not (out / "results.json").exists()


def test_a_lock_planted_as_a_hard_link_is_refused_and_not_truncated(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    out = tmp_path / "out"
    out.mkdir()
    os.link(victim, out / LOCK_NAME)
    with pytest.raises(InputError, match="hard link"):
        OutDirLock(out).acquire()
    assert victim.read_text() == "keep me"


def test_the_lock_file_is_removed_on_release_and_the_folder_locks_again(tmp_path):
    with OutDirLock(tmp_path):
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())
    assert not (tmp_path / LOCK_NAME).exists()
    with OutDirLock(tmp_path):
        assert (tmp_path / LOCK_NAME).exists()


@pytest.mark.parametrize("planted", ["file", "folder"])
def test_a_linked_per_route_file_or_folder_is_not_written_through(tmp_path, planted):
    outside = tmp_path / "outside"
    outside.mkdir()
    victim = outside / "metric_info.json"
    victim.write_text("keep me")
    out = tmp_path / "out"
    if planted == "file":
        (out / SAVE_NAME).mkdir(parents=True)
        (out / SAVE_NAME / "metric_info.json").symlink_to(victim)
    else:
        out.mkdir()
        (out / SAVE_NAME).symlink_to(outside, target_is_directory=True)
    recs, code = run(out)
    assert code == 0 and recs[KEY]["status"] == "Perfect"  # the route's record stands
    assert victim.read_text() == "keep me" and sorted(p.name for p in outside.iterdir()) == ["metric_info.json"]
    assert "metric_info.json:" in recs[KEY]["fault"] and "symbolic link" in recs[KEY]["fault"]


def test_atomic_write_with_a_root_refuses_links_below_it(tmp_path, umask_022):
    (tmp_path / "real").mkdir()
    (tmp_path / "sub").symlink_to(tmp_path / "real", target_is_directory=True)
    with pytest.raises(LinkRefused):
        atomic_write_text(tmp_path / "sub" / "f.txt", "x", root=tmp_path)
    assert list((tmp_path / "real").iterdir()) == []
    atomic_write_text(tmp_path / "sub" / "f.txt", "x")  # without a root, links are followed as before
    assert file_mode(tmp_path / "real" / "f.txt") == 0o644


# ---------------------------------------------------------------------------------------------- layouts
def _layouts_with_route0_as(tmp_path, target_of) -> Path:
    layout_id = load_routes(ROUTES, "0")[0].layout_id
    folder = tmp_path / "layouts"
    folder.mkdir()
    (folder / f"{layout_id}.json").symlink_to(target_of(folder, layout_id))
    return folder


def test_a_layout_link_leaving_the_layouts_folder_is_refused(capsys, tmp_path):
    folder = _layouts_with_route0_as(tmp_path, lambda f, lid: ROOT / "scenarios" / "layouts" / f"{lid}.json")
    line = one_error(capsys, "--agent", "expert", "--route-ids", "0", "--layouts", folder, "--out", tmp_path / "out")
    assert "symbolic link" in line and "outside the layouts folder" in line
    assert not (tmp_path / "out").exists()


def test_a_layout_link_to_a_file_in_the_same_folder_is_allowed(tmp_path):
    def inside(folder, lid):
        copy = folder / "copy_of_route0.json"
        copy.write_bytes((ROOT / "scenarios" / "layouts" / f"{lid}.json").read_bytes())
        return copy.name  # a relative link, inside the folder

    folder = _layouts_with_route0_as(tmp_path, inside)
    recs, code = run(tmp_path / "out", layouts=str(folder))
    assert code == 0 and recs[KEY]["status"] == "Perfect"


# ------------------------------------------------------------------------------ a record for another route
@pytest.mark.parametrize("forged", ["RouteScenario_999_rep0", None])
def test_a_record_for_an_unscheduled_route_is_a_fault_of_the_task(tmp_path, monkeypatch, forged):
    from wzbench.runner.episode import run_route

    class ForgingExecutor:  # route 0's worker hands back a record naming another route (or no record)
        def run(self, tasks, on_done):
            for task in tasks:
                rec, info = run_route(task)
                if task.route_id == 0:
                    rec = None if forged is None else {**rec, "route_id": forged}
                on_done(task, rec, info)

    monkeypatch.setattr(run_mod, "InProcessExecutor", ForgingExecutor)
    recs, code = run(tmp_path, route_ids="0,1")
    assert sorted(recs) == [KEY, "RouteScenario_1_rep0"]
    assert recs["RouteScenario_1_rep0"]["status"] == "Perfect"
    bad = recs[KEY]
    assert bad["status"] == "Failed - Agent crashed" and bad["scores"]["score_composed"] == 0
    assert repr(forged) in bad["fault"] and "discarded" in bad["fault"] and "Simulation crashed" not in bad["fault"]


# ------------------------------------------------------------------------------------------ decision rate
@pytest.mark.parametrize("value", ["0", "float('nan')", "-10", "40", "'10'", "None", "True"])
def test_a_bad_decision_rate_on_the_agent_class_is_one_line(capsys, tmp_path, value):
    f = tmp_path / "agent.py"
    f.write_text(f"from agents.expert import ExpertAgent\n\nclass Agent(ExpertAgent):\n    decision_hz = {value}\n")
    line = one_error(capsys, "--agent", f"{f}:Agent", "--route-ids", "0", "--out", tmp_path / "out")
    assert "decision_hz" in line and "(0, 20]" in line
    assert not (tmp_path / "out").exists()


def test_decision_every_refuses_bad_rates_set_on_an_instance():
    from wzbench.api.contract import decision_every

    class Agent:
        decision_hz = 10.0

    a = Agent()
    assert decision_every(a) == 2
    for bad in (0, 0.0, math.nan, -1.0, 21.0, None, "10"):
        a.decision_hz = bad
        with pytest.raises(ValueError, match="decision_hz"):
            decision_every(a)


# ------------------------------------------------------------------------------- agent files at import
@pytest.mark.parametrize("body,needle", [
    ("import sys\nsys.exit(3)\n", "sys.exit(3)"),
    ("raise SystemExit('bye')\n", "sys.exit('bye')"),
    ("class Escape(BaseException):\n    pass\n\nraise Escape('out')\n", "Escape: out"),
    ("raise RuntimeError('first\\nsecond')\n", "RuntimeError: first"),
])
def test_an_agent_file_that_exits_or_raises_at_import_is_one_line(capsys, tmp_path, body, needle):
    f = tmp_path / "agent.py"
    f.write_text(body)
    line = one_error(capsys, "--agent", f"{f}:Agent", "--route-ids", "0", "--out", tmp_path / "out")
    assert str(f) in line and needle in line and "second" not in line


# ------------------------------------------------------------------------------------- a cut results.json
def test_a_cut_results_json_is_rebuilt_from_the_copy_and_the_file_is_kept(capsys, tmp_path):
    ref, _ = run(tmp_path / "ref", route_ids="0-2")
    out = tmp_path / "out"
    run(out, route_ids="0-2")
    full = (out / "results.json").read_text()
    (out / "results.json").write_text(full[: len(full) // 2])  # cut mid-file
    capsys.readouterr()
    recs, code = run(out, route_ids="0-2", resume=True)
    text = capsys.readouterr().out
    said = [ln for ln in text.splitlines() if ln.startswith("resume:")]
    assert code == 0 and len(said) == 1
    assert "results.json was unreadable" in said[0] and "recovered 3 routes from wzbench/results.prev.json, 0 to " \
        "re-run" in said[0]
    assert not any(ln.startswith("RouteScenario_") for ln in text.splitlines())  # nothing driven again
    assert (out / "wzbench" / "results.unreadable-1.json").read_text() == full[: len(full) // 2]
    doc = json.loads((out / "results.json").read_text())
    assert without_wall_clock(doc) == without_wall_clock(json.loads(full))
    assert {k: r["trajectory_hash"] for k, r in recs.items()} == {k: r["trajectory_hash"] for k, r in ref.items()}


def test_without_the_copy_the_routes_in_routes_csv_are_re_run(capsys, tmp_path):
    out = tmp_path / "out"
    first, _ = run(out, route_ids="0-2")
    (out / "wzbench" / "results.prev.json").unlink()
    (out / "results.json").write_text('{"_checkpoint": {"records": [{"route_id": "RouteScen')
    csv_text = (out / "routes.csv").read_text()
    (out / "routes.csv").write_text(csv_text[: csv_text.rindex("\n", 0, len(csv_text) - 1) + 40])  # last row cut
    capsys.readouterr()
    recs, code = run(out, route_ids="0-2", resume=True)
    text = capsys.readouterr().out
    said = [ln for ln in text.splitlines() if ln.startswith("resume:")]
    assert len(said) == 1 and "recovered 0 routes (wzbench/results.prev.json is missing or unreadable), 2 to " \
        "re-run (in routes.csv" in said[0]
    assert sum(ln.startswith("RouteScenario_") for ln in text.splitlines()) == 3  # all three driven again
    assert code == 0 and {k: r["trajectory_hash"] for k, r in recs.items()} == \
        {k: r["trajectory_hash"] for k, r in first.items()}
    assert (out / "wzbench" / "results.unreadable-1.json").exists()


# --------------------------------------------------------------------------------------------- full disk
@pytest.mark.parametrize("code_", [errno.ENOSPC, errno.EDQUOT])
def test_a_full_disk_is_one_line_with_the_resume_command_and_keeps_what_was_written(capsys, tmp_path, monkeypatch,
                                                                                    code_):
    real = results_mod.atomic_write_text
    calls = []

    def writer(path, text, root=None):
        if Path(path).name == "results.json":
            calls.append(path)
            if len(calls) == 3:  # the start, route 0, then route 1: the disk is full
                raise OSError(code_, os.strerror(code_))
        real(path, text, root=root)

    monkeypatch.setattr(results_mod, "atomic_write_text", writer)
    out = tmp_path / "out"
    line = one_error(capsys, "--agent", "expert", "--route-ids", "0,1", "--out", out)
    assert line.startswith(f"wzbench: error: {out / 'results.json'}: <write>: ")
    assert f"disk full ({os.strerror(code_)})" in line
    assert line.endswith(f"free space and resume with: wzbench run --agent expert --routes {ROUTES} --route-ids 0,1 "
                         f"--workers 0 --out {out} --resume")
    kept = json.loads((out / "results.json").read_text())["_checkpoint"]["records"]
    assert [r["route_id"] for r in kept] == [KEY]  # what was written before the disk filled is whole
    assert not list(out.rglob("*.tmp")) and not (out / LOCK_NAME).exists()
    monkeypatch.setattr(results_mod, "atomic_write_text", real)
    recs, code = run(out, route_ids="0,1", resume=True)
    assert code == 0 and sorted(recs) == [KEY, "RouteScenario_1_rep0"]


# ---------------------------------------------------------------------------------- path agents' config
@pytest.mark.parametrize("agent", ["expert", "map_follower"])
def test_the_path_agents_refuse_unknown_config_keys(capsys, tmp_path, agent):
    line = one_error(capsys, "--agent", agent, "--route-ids", "0", "--agent-config", '{"speed": 3}',
                     "--out", tmp_path / "out")
    assert "--agent-config: speed: not a config key" in line and "allowed: none" in line
    assert not (tmp_path / "out").exists()


def test_registry_defaults_still_pass_their_checks():
    from wzbench.api.registry import REGISTRY, resolve_agent

    for name in ("expert", "map_follower", "rules", "rules_hull"):
        spec = resolve_agent(name)
        spec.check_config(spec.config(announce=False))
    assert REGISTRY["rules_hull"][1] == {"grouping": "hull"}
