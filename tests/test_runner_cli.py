"""`wzbench run` bad input: one line on stderr naming the file / field / allowed values, exit code 2."""
import subprocess
import sys
from pathlib import Path

import pytest

from wzbench.cli import main

ROOT = Path(__file__).resolve().parents[1]
ROUTES = str(ROOT / "scenarios" / "workzoneplan228.xml")


def call(capsys, *args):
    try:
        code = main(["run", *args])
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize("args,needles", [
    (["--agent", "nope"], ["--agent", "nope", "expert", "map_follower"]),
    (["--agent", "missing_file.py:Agent"], ["missing_file.py", "does not exist"]),
    (["--agent", f"{ROOT / 'agents' / 'expert.py'}:NoSuchClass"], ["NoSuchClass"]),
    (["--agent", "expert", "--routes", "nowhere.xml"], ["nowhere.xml", "not found"]),
    (["--agent", "expert", "--route-ids", "0-x"], ["0-x", "0-11,40"]),
    (["--agent", "expert", "--route-ids", "9999"], ["9999", "available: 0-227"]),
    (["--agent", "expert", "--workers", "-1"], ["--workers", ">= 0"]),
    (["--agent", "expert", "--repetitions", "0"], ["--repetitions", ">= 1"]),
    (["--agent", "expert", "--executor", "slurm"], ["--executor", "local, ray"]),
    (["--agent", "expert", "--videos", "some"], ["--videos", "none, failed, all"]),
    (["--agent", "expert", "--tick-cap", "0"], ["--tick-cap"]),
    (["--agent", "expert", "--agent-timeout", "0"], ["--agent-timeout"]),
    (["--agent", "expert", "--workers", "two"], ["--workers", "invalid int value"]),
    ([], ["--agent"]),
])
def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path, args, needles):
    if "--routes" not in args:
        args = [*args, "--routes", ROUTES]
    code, err = call(capsys, *args, "--out", str(tmp_path / "out"))
    assert code == 2
    assert err.count("\n") == 1, err
    for n in needles:
        assert n in err
    assert not (tmp_path / "out" / "results.json").exists()


def test_bad_agent_config(capsys, tmp_path):
    cfg = tmp_path / "cfg.json"
    cfg.write_text("[1, 2]")
    code, err = call(capsys, "--agent", "expert", "--routes", ROUTES, "--agent-config", str(cfg),
                     "--out", str(tmp_path / "out"))
    assert code == 2 and str(cfg) in err and "JSON object" in err


def test_missing_layout_names_the_route(capsys, tmp_path):
    xml = tmp_path / "routes.xml"
    xml.write_text(Path(ROUTES).read_text())
    code, err = call(capsys, "--agent", "expert", "--routes", str(xml), "--route-ids", "4",
                     "--out", str(tmp_path / "out"))
    assert code == 2 and "route 4.layout" in err and "not found" in err


def test_no_traceback_from_the_real_command(tmp_path):
    r = subprocess.run([sys.executable, "-m", "wzbench", "run", "--agent", "expert", "--routes", ROUTES,
                        "--route-ids", "3-1", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr and "3-1" in r.stderr


def test_ray_executor_without_ray_is_a_clear_error(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the optional extra were not installed
    code, err = call(capsys, "--agent", "expert", "--routes", ROUTES, "--executor", "ray",
                     "--out", str(tmp_path / "out"))
    assert code == 2 and "wzbench[ray]" in err
