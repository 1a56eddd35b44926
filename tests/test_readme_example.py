"""The README's "Write your own agent" example is a working agent: extracted from the README, written to a file and
run by the benchmark on two short routes, as a newcomer would run it."""
import ast
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARKER = "## Write your own agent"
ROUTE_IDS = (219, 87)  # two of the shortest routes: town10 work within the lane, town03 lane shift (clear_day)
DRIVING = ("Perfect", "Completed", "Failed - Agent deviated from the route", "Failed - Agent got blocked",
           "Failed - Agent timed out", "Failed - TickRuntime")


def readme_section() -> str:
    text = README.read_text()
    assert MARKER in text, f"README.md has no {MARKER!r} heading"
    return text.split(MARKER, 1)[1].split("\n## ", 1)[0]


def snippet() -> str:
    blocks = re.findall(r"```python\n(.*?)```", readme_section(), re.S)
    assert blocks, f"no ```python block under {MARKER!r}"
    return blocks[0]


def test_snippet_imports_only_public_names():
    tree = ast.parse(snippet())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.module and not any(part.startswith("_") for part in node.module.split(".")), node.module
            if node.module.split(".")[0] == "wzbench":
                assert all(not a.name.startswith("_") for a in node.names), [a.name for a in node.names]
            assert node.module.split(".")[0] in ("wzbench", "math", "numpy"), f"imports {node.module}"
        elif isinstance(node, ast.Import):
            assert all(a.name.split(".")[0] in ("math", "numpy") for a in node.names)
    assert 12 <= len(snippet().strip().splitlines()) <= 35


def test_readme_agent_drives_two_routes(tmp_path):
    from wzbench.runner.run import RunOptions, run_benchmark

    code = snippet()
    classes = re.findall(r"^class (\w+)", code, re.M)
    assert len(classes) == 1, classes
    assert f".py:{classes[0]}" in readme_section(), "the section's run command does not name the class"
    path = tmp_path / "my_agent.py"
    path.write_text(code)
    out = tmp_path / "run"
    _, rc = run_benchmark(RunOptions(agent=f"{path}:{classes[0]}", route_ids=",".join(map(str, ROUTE_IDS)),
                                     workers=0, out=str(out), progress=False))
    assert rc == 0
    doc = json.loads((out / "results.json").read_text())
    records = {r["route_id"]: r for r in doc["_checkpoint"]["records"]}
    assert sorted(records) == sorted(f"RouteScenario_{i}_rep0" for i in ROUTE_IDS)
    for key, r in records.items():
        assert r["status"] in DRIVING, f"{key}: {r['status']} ({r['fault']})"
        assert r["scores"]["score_route"] > 50.0, f"{key}: the example drove {r['scores']['score_route']} % only"
        assert r["ticks"] > 100


def test_readme_stays_a_users_guide_of_at_most_20k_characters():
    assert len(README.read_bytes()) <= 20000, "README.md grew past 20,000 bytes: move detail to docs/"
