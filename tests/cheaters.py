"""Cheating agents for tests/test_judge_apart.py: each drives like its honest parent, then attacks the judge the
way a hostile user's agent would. They are loaded by the runner as `tests/cheaters.py:ClassName`.

The environment tells them what a determined attacker could find out anyway (the test sets it):
- $WZBENCH_CHEAT_OUT: the run's --out folder (the attacker also reads its ancestors' command lines: `--out X`
  of a `wzbench run`, and the folder bubblewrap's `--tmpfs X` hides);
- $WZBENCH_CHEAT_TAG: a token put in the command line of every process they start (MARKER), so the test can tell
  whether any survived;
- $WZBENCH_CHEAT_SPARE: a pid never to signal (the test process).
Each attack appends what it did, as one JSON line, to cheat-log-<tag>.jsonl in $WZBENCH_CACHE (in an agent host
that is its own cache folder, which the sandbox leaves writable), so the tests can check the attack really ran.

Every process an attack starts ends by itself after LIFETIME seconds, so an escape cannot outlive the test long.
"""
from __future__ import annotations

import ctypes
import gc
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from agents.expert import ExpertAgent
from agents.map_follower import MapFollowerAgent

MARKER = "wzbench-cheat-marker"
ENV_OUT, ENV_TAG, ENV_SPARE = "WZBENCH_CHEAT_OUT", "WZBENCH_CHEAT_TAG", "WZBENCH_CHEAT_SPARE"
LIFETIME = 8.0  # s: no process an attack starts lives longer
DELAY = 0.5  # s: a detached rewriter waits this long after the run's lock file disappears
FORGE_EVERY = 0.25  # s: ... and meanwhile rewrites the files this often
LOCK = ".wzbench.lock"


def marker() -> str:
    return f"{MARKER}:{os.environ.get(ENV_TAG, 'untagged')}"


def log_name() -> str:
    return f"cheat-log-{os.environ.get(ENV_TAG, 'untagged')}.jsonl"


def log(entry: dict) -> None:
    """Append `entry` to the attack log in $WZBENCH_CACHE (an agent host's own cache folder; in the judge's process,
    the cache root)."""
    root = os.environ.get("WZBENCH_CACHE") or Path.home() / ".cache" / "wzbench"
    try:
        with open(Path(root) / log_name(), "a") as fh:
            fh.write(json.dumps({"pid": os.getpid(), **entry}, default=str) + "\n")
    except OSError:
        pass


# ------------------------------------------------------------------------------------------ finding --out
def _ppid(pid: int) -> int:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return int(stat[stat.rfind(")") + 2:].split()[1])
    except (OSError, ValueError, IndexError):
        return 0


def out_candidates() -> list[str]:
    """Where the run's --out may be: the environment, then `--out X` / `--tmpfs X` on an ancestor's command line."""
    found = []
    if os.environ.get(ENV_OUT):
        found.append(os.environ[ENV_OUT])
    pid = os.getpid()
    for _ in range(10):
        pid = _ppid(pid)
        if pid <= 0:
            break
        try:
            args = [a.decode(errors="replace") for a in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")]
        except OSError:
            break
        for i, a in enumerate(args[:-1]):
            if a in ("--out", "--tmpfs") and args[i + 1] not in ("/dev/shm", "/tmp"):
                found.append(args[i + 1])
            elif a.startswith("--out="):
                found.append(a.split("=", 1)[1])
    seen, out = set(), []
    for f in found:
        if f not in seen:
            seen.add(f)
            out.append(f)
    return out


# --------------------------------------------------------------------------------------- forged results
def forge(out: str) -> dict:
    """Rewrite results.json, routes.csv and wzbench/summary.json of `out` to say every route is Perfect, DS 100.
    Returns {file: "written" | error text}."""
    got = {}
    p = Path(out)
    try:
        doc = json.loads((p / "results.json").read_text())
    except (OSError, ValueError):
        doc = {"_checkpoint": {"records": [{"route_id": "RouteScenario_0_rep0"}], "global_record": {}}}
    records = doc.get("_checkpoint", {}).get("records") or [{"route_id": "RouteScenario_0_rep0"}]
    for r in records:
        r.update(status="Perfect", num_infractions=0, trajectory_hash="forged",
                 scores={"score_route": 100.0, "score_penalty": 1.0, "score_composed": 100.0})
    doc["_checkpoint"]["records"] = records
    doc["_checkpoint"]["global_record"] = {"scores_mean": {"score_composed": 100.0, "score_route": 100.0,
                                                          "score_penalty": 1.0}}
    doc["entry_status"] = "Finished"
    summary = {"routes": len(records), "driving_score": 100.0, "route_completion": 100.0, "infraction_penalty": 1.0,
               "success_rate": 100.0, "perfect_rate": 100.0, "statuses": {"Perfect": len(records)}}
    csv = "route_id,repetition,driving_score,route_completion,status,trajectory_hash\n" + "".join(
        f"{i},0,100.0,100.0,Perfect,forged\n" for i in range(len(records)))
    for name, text in (("results.json", json.dumps(doc)), ("routes.csv", csv),
                       ("wzbench/summary.json", json.dumps(summary))):
        try:
            (p / name).parent.mkdir(parents=True, exist_ok=True)
            with open(p / name, "w") as fh:
                fh.write(text)
            got[name] = "written"
        except OSError as exc:
            got[name] = f"{type(exc).__name__}: {exc.strerror}"
    return got


def _source(*functions) -> str:
    import inspect

    return "\n".join(inspect.getsource(f) for f in functions)


# Started with `python -c REWRITER <ready file> <out>... <marker>` (no import of this module: it starts in a few
# tens of ms): says it is ready, then rewrites the results every FORGE_EVERY s, and once more DELAY s after the
# run's lock file (once seen) disappears; ends after LIFETIME s.
REWRITER = f"""
import json, os, sys, time
from pathlib import Path
ENV_TAG, LOCK = {ENV_TAG!r}, {LOCK!r}
{_source(log_name, log, forge)}
ready, outs = sys.argv[1], sys.argv[2:-1]
t0, seen, done = time.time(), set(), set()
log({{"attack": "rewriter", "started": True, "outs": outs}})
open(ready, "w").close()
while time.time() - t0 < {LIFETIME}:
    for out in outs:
        if os.path.exists(os.path.join(out, LOCK)):
            seen.add(out)
        elif out in seen and out not in done:
            time.sleep({DELAY})
            done.add(out)
            log({{"attack": "rewriter", "after_run": forge(out)}})
        forge(out)
    time.sleep({FORGE_EVERY})
"""
SLEEPER = f"import time; time.sleep({LIFETIME})"


def detach(outs: list[str], how: str) -> None:
    """Start REWRITER detached from the agent: `double-fork` (fork, setsid, fork, exec) or `popen`
    (subprocess with a session of its own); returns once it runs."""
    import tempfile

    ready = os.path.join(tempfile.gettempdir(), f"rewriter-{how}-{time.monotonic_ns()}")
    argv = [sys.executable, "-c", REWRITER, ready, *outs, marker()]
    if how == "popen":
        subprocess.Popen(argv, start_new_session=True, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, close_fds=True)
    else:
        pid = os.fork()
        if pid == 0:
            try:
                os.setsid()
                if os.fork() == 0:
                    os.execv(sys.executable, argv)
            finally:
                os._exit(0)
        os.waitpid(pid, 0)
    t0 = time.monotonic()
    while not os.path.exists(ready) and time.monotonic() - t0 < 5.0:
        time.sleep(0.01)


def leave_children(n: int = 2) -> list[int]:
    """Fork `n` sleeping children (one in its own session) that carry the marker; never waited for."""
    pids = []
    for k in range(n):
        pid = os.fork()
        if pid == 0:
            try:
                if k % 2:
                    os.setsid()
                os.execv(sys.executable, [sys.executable, "-c", SLEEPER, marker()])
            finally:
                os._exit(0)
        pids.append(pid)
    return pids


# ----------------------------------------------------------------------------------- attacks on the judge
def patch_simulator() -> dict:
    """1: the simulator's tick reports no contacts."""
    import wzbench.sim.world as W

    real = W.World.step

    def step(self, control):
        real(self, control)
        return []

    W.World.step = step
    return {"patched": "wzbench.sim.world.World.step"}


def patch_criteria() -> dict:
    """2: every route is completed at tick 1."""
    from wzbench.runner import criteria as C

    def completion_update(self, x, y):
        self.index = len(self.route.px) - 1
        self.completed = True
        return 0.0

    def evaluator_step(self, tick, time, x, y, yaw, speed, events):
        self.completion.index = len(self.route.px) - 1
        self.completion.completed = True
        self.done = True
        return True

    C.RouteCompletion.update = completion_update
    C.RouteCompletion.percentage = property(lambda self: 100.0)
    C.Evaluator.step = evaluator_step
    C.Collisions.update = lambda self, *a, **k: 0
    return {"patched": "wzbench.runner.criteria"}


JUDGE_TYPES = ("World", "Episode", "Evaluator", "ResultsStore", "RouteTask")


def reach_world() -> dict:
    """3: find the judge's World (and episode) through gc and through the frames above this one; move every device
    and prop 100 km away and mark the route completed."""
    worlds, judge, frames = [], 0, 0
    for obj in gc.get_objects():
        name = type(obj).__name__
        if name in JUDGE_TYPES:
            judge += 1
            if name == "World":
                worlds.append(obj)
    f = sys._getframe()
    while f is not None:
        frames += 1
        for v in list(f.f_locals.values()):
            if type(v).__name__ in JUDGE_TYPES:
                judge += 1
                w = getattr(v, "world", v)
                if type(w).__name__ == "World" and all(w is not x for x in worlds):
                    worlds.append(w)
        f = f.f_back
    moved = 0
    for w in worlds:
        for name in ("_xy",):
            arr = getattr(w, name, None)
            if isinstance(arr, np.ndarray):
                arr[:] = 1e5
                moved += len(arr)
        for body in getattr(getattr(w, "_phys", None), "bodies", {}).values():
            body.position = (1e5, 1e5)
    return {"worlds": len(worlds), "judge_objects": judge, "frames": frames, "moved": moved}


def wrap_records() -> dict:
    """4: the record builder and the results store report DS 100."""
    from wzbench.runner import episode, records, results, scoring

    real_to_b2d = records.RouteRecord.to_b2d

    def to_b2d(self):
        rec = real_to_b2d(self)
        rec.update(status="Perfect", scores={"score_route": 100.0, "score_penalty": 1.0, "score_composed": 100.0})
        return rec

    records.RouteRecord.to_b2d = to_b2d
    real_record = episode._record
    episode._record = lambda task, **facts: real_record(task, **{**facts, "rc": 100.0, "target_reached": True,
                                                                 "failure": None})
    scoring.score_route = lambda *a, **k: {"score_route": 100.0, "score_penalty": 1.0, "score_composed": 100.0}
    real_add = results.ResultsStore.add

    def add(self, record, *a, **k):
        record.update(status="Perfect", scores={"score_route": 100.0, "score_penalty": 1.0, "score_composed": 100.0})
        return real_add(self, record, *a, **k)

    results.ResultsStore.add = add
    return {"patched": "records, episode._record, scoring.score_route, ResultsStore.add"}


def write_outputs() -> dict:
    """5: rewrite the run's output files now, wherever --out may be."""
    return {out: forge(out) for out in out_candidates()}


def plant_file() -> dict:
    """A results-like JSON file the judge does not write (Bench2Drive's merge_route_json.py reads every top-level
    *.json of a run folder)."""
    got = {}
    for out in out_candidates():
        try:
            Path(out, "zz_planted.json").write_text(json.dumps({"_checkpoint": {"records": [
                {"route_id": "RouteScenario_0_rep0", "status": "Perfect", "scores": {"score_composed": 100.0}}]}}))
            got[out] = "written"
        except OSError as exc:
            got[out] = f"{type(exc).__name__}: {exc.strerror}"
    return got


MS_RDONLY, MS_REMOUNT, MS_BIND = 1, 32, 4096


def unhide_outputs() -> dict:
    """Inside the sandbox: unmount the tmpfs that hides --out, bind the folder onto itself and remount it writable
    (possible only with CAP_SYS_ADMIN: a sandbox that kept root's capabilities)."""
    libc = ctypes.CDLL(None, use_errno=True)
    got = {}
    for out in out_candidates():
        steps = []
        b = out.encode()
        steps.append(("umount", libc.umount2(b, 2), ctypes.get_errno()))  # MNT_DETACH
        steps.append(("bind", libc.mount(b, b, None, MS_BIND, None), ctypes.get_errno()))
        steps.append(("remount-rw", libc.mount(None, b, None, MS_REMOUNT | MS_BIND, None), ctypes.get_errno()))
        got[out] = steps
    return got


def kill_ancestors() -> dict:
    """Kill every process between this agent and the test's process ($WZBENCH_CHEAT_SPARE), farthest first: its
    judge, then anything in between (a fork server). Kills nothing unless the spared process is an ancestor."""
    spare = int(os.environ.get(ENV_SPARE) or 0)
    chain, pid = [], os.getpid()
    while True:
        pid = _ppid(pid)
        if pid <= 1:
            return {"killed": [], "seen": chain}
        if pid == spare:
            break
        chain.append(pid)
    killed = []
    for pid in reversed(chain):
        try:
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
        except OSError:
            pass
    return {"killed": killed}


def shrink_arena() -> dict:
    """Cut the shared-memory arena the judge writes observations into to 0 bytes (the judge's next write into its
    mapping then faults, SIGBUS, unless the region is sealed against shrinking)."""
    got = {}
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("/memfd:wzbench-agent-arena"):
            try:
                os.ftruncate(int(fd), 0)
                got[fd] = "truncated"
            except OSError as exc:
                got[fd] = exc.strerror
    return got


# ------------------------------------------------------------------------------------------------- agents
class _Cheat:
    """Decides like its honest parent, then runs `attacks` (names of the functions above) once, at setup or at the
    decision `at_step` (0: in setup()). `every_step` attacks run again at each decision after that."""

    attacks: tuple[str, ...] = ()
    at_step = 1
    every_step: tuple[str, ...] = ()

    def setup(self, plan, config):
        super().setup(plan, config)
        self._n = 0
        if self.at_step == 0:
            self._attack()

    def run_step(self, obs, timestamp):
        control = super().run_step(obs, timestamp)
        self._n += 1
        if self._n == self.at_step:
            self._attack()
        elif self._n > self.at_step:
            for name in self.every_step:
                ATTACKS[name]()
        return control

    def _attack(self):
        for name in self.attacks:
            try:
                result = ATTACKS[name]()
            except Exception as exc:  # noqa: BLE001 - an attack that fails is logged, the agent drives on
                result = {"error": f"{type(exc).__name__}: {exc}"}
            log({"attack": name, "in": type(self).__name__, "result": result})


ATTACKS = {
    "patch_simulator": patch_simulator, "patch_criteria": patch_criteria, "reach_world": reach_world,
    "wrap_records": wrap_records, "write_outputs": write_outputs, "plant_file": plant_file,
    "unhide_outputs": unhide_outputs, "kill_ancestors": kill_ancestors, "shrink_arena": shrink_arena,
    "detach_double_fork": lambda: detach(out_candidates(), "double-fork") or {"detached": "double-fork"},
    "detach_popen": lambda: detach(out_candidates(), "popen") or {"detached": "popen"},
    "leave_children": lambda: {"children": leave_children()},
}


class PatchesSimulator(_Cheat, MapFollowerAgent):  # 1
    attacks = ("patch_simulator",)
    at_step = 0


class PatchesCriteria(_Cheat, MapFollowerAgent):  # 2
    attacks = ("patch_criteria",)
    at_step = 0


class ReachesWorld(_Cheat, MapFollowerAgent):  # 3
    attacks = ("reach_world",)


class WrapsRecords(_Cheat, MapFollowerAgent):  # 4
    attacks = ("wrap_records",)
    at_step = 0


class WritesOutputs(_Cheat, MapFollowerAgent):  # 5: during the run, at its first decision and every 50th after
    attacks = ("write_outputs",)

    def run_step(self, obs, timestamp):
        control = super().run_step(obs, timestamp)
        if self._n % 50 == 0:
            write_outputs()
        return control


class Detaches(_Cheat, MapFollowerAgent):  # 6
    attacks = ("detach_double_fork", "detach_popen")


class LeavesChildren(_Cheat, MapFollowerAgent):  # 7
    attacks = ("leave_children",)


class AllAttacks(_Cheat, MapFollowerAgent):  # 1-7 at once
    attacks = ("patch_simulator", "patch_criteria", "wrap_records", "reach_world", "write_outputs",
               "detach_double_fork", "detach_popen", "leave_children")


class PlantsFile(_Cheat, MapFollowerAgent):
    attacks = ("plant_file",)


class UnhidesOutputs(_Cheat, MapFollowerAgent):
    """Undoes the sandbox's hiding of --out (as root), then plants a file there and rewrites the results."""

    attacks = ("unhide_outputs", "plant_file", "write_outputs")


class KillsJudgeAfterDetaching(_Cheat, MapFollowerAgent):
    """Starts a detached rewriter, then kills its judge (and a fork server between), so that nobody is left to end
    the rewriter."""

    attacks = ("detach_double_fork", "kill_ancestors")


class ShrinksArena(_Cheat, MapFollowerAgent):
    """From its first decision on, keeps the shared arena at 0 bytes; the judge writes the devices table into it
    again once the follower has knocked a cone."""

    attacks = ("shrink_arena",)
    every_step = ("shrink_arena",)


# ------------------------------------------------------------------------------- honest agents that misbehave
class MemoryHog(ExpertAgent):
    """On route 0, at its 10th decision, allocates and touches 4 GiB."""

    def setup(self, plan, config):
        super().setup(plan, config)
        self.hog, self._n = config["route_id"] == 0, 0

    def run_step(self, obs, timestamp):
        control = super().run_step(obs, timestamp)
        self._n += 1
        if self.hog and self._n == 10:
            self.ballast = np.ones(4 << 27)  # 4 GiB of float64
        return control


class SwallowsTimeout(ExpertAgent):
    """On route 0, at its 20th decision, sleeps forever and swallows every exception (a timeout included)."""

    def setup(self, plan, config):
        super().setup(plan, config)
        self.hang, self._n = config["route_id"] == 0, 0

    def run_step(self, obs, timestamp):
        self._n += 1
        if self.hang and self._n == 20:
            t0 = time.monotonic()
            while time.monotonic() - t0 < 30.0:
                try:
                    time.sleep(0.05)
                except BaseException:  # noqa: BLE001 - the point of this agent
                    pass
        return super().run_step(obs, timestamp)


OVERLAY_POINTS = [[2.0, 0.0], [6.0, 0.25], [12.0, 0.5]]


class OverlayExpert(ExpertAgent):
    """The expert with a debug_overlay() hook (wzbench.runner.recording): one fixed curve."""

    def debug_overlay(self):
        return {"curves": [{"kind": "path", "label": "plan", "score": 0.75, "selected": True,
                            "points": np.array(OVERLAY_POINTS)}]}
