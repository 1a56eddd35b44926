"""SIGKILL the benchmark at different moments, rerun with --resume: the final results.json equals the one of an
uninterrupted run (wall times apart), and the killed run leaves no worker processes behind."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wzbench.runner.results import without_wall_clock

ROOT = Path(__file__).resolve().parents[1]
ROUTE_IDS = "0-5"
N = 6


def cmd(out, *extra):
    return [sys.executable, "-m", "wzbench", "run", "--agent", "expert", "--routes",
            str(ROOT / "scenarios" / "workzoneplan228.xml"), "--route-ids", ROUTE_IDS, "--workers", "2",
            "--no-progress", "--out", str(out), *extra]




def progress(out):
    try:
        return json.loads((out / "results.json").read_text())["_checkpoint"]["progress"][0]
    except (OSError, ValueError, KeyError):
        return -1


def children(pid):
    try:
        return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return None


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie waiting for its reaper is dead too
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("uninterrupted")
    subprocess.run(cmd(out), cwd=ROOT, check=True, capture_output=True)
    return out


@pytest.mark.parametrize("kill_after", [0, 3])
def test_sigkill_then_resume_gives_the_uninterrupted_results(reference, tmp_path, kill_after):
    out = tmp_path / "run"
    proc = subprocess.Popen(cmd(out), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = None
    while proc.poll() is None and progress(out) < kill_after:
        workers = children(proc.pid) or workers
        time.sleep(0.01)
    workers = children(proc.pid) or workers
    assert proc.poll() is None, "the run finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = progress(out)
    assert killed_at < N
    if workers:
        deadline = time.monotonic() + 10  # generous: only the kernel's delivery of PDEATHSIG is awaited
        while any(alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(alive(w) for w in workers), "worker processes outlived the killed run"
    # the partial file is a valid checkpoint
    if killed_at >= 0:
        partial = json.loads((out / "results.json").read_text())
        assert partial["entry_status"] == "Started" and partial["_checkpoint"]["global_record"] == {}
    done = subprocess.run(cmd(out, "--resume"), cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    resumed = without_wall_clock(json.loads((out / "results.json").read_text()))
    assert resumed == without_wall_clock(json.loads((reference / "results.json").read_text()))
    ran = [line for line in done.stdout.splitlines() if line.startswith("RouteScenario_")]
    assert len(ran) == N - max(killed_at, 0)  # recorded routes were not run again


def test_resume_refuses_another_agent_and_keeps_the_file(reference, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    before = (out / "results.json").read_bytes()
    bad = subprocess.run([c if c != "expert" else "map_follower" for c in cmd(out, "--resume")], cwd=ROOT,
                         capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "agent" in bad.stderr and "Traceback" not in bad.stderr
    again = subprocess.run(cmd(out), cwd=ROOT, capture_output=True, text=True)  # no --resume: refuses too
    assert again.returncode == 2 and "--resume" in again.stderr
    assert (out / "results.json").read_bytes() == before
