"""The quick-look route subset (scenarios/subsets/mini.txt): its rule, its coverage of the catalogue, the make
target that runs it and the reference numbers the README gives for it."""
import functools
import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROUTES = ROOT / "scenarios" / "workzoneplan228.xml"
LAYOUTS = ROOT / "scenarios" / "layouts"
MINI = ROOT / "scenarios" / "subsets" / "mini.txt"

sys.path.insert(0, str(ROOT / "benchmarks"))
import subset_reference  # noqa: E402


@functools.lru_cache(maxsize=1)
def catalogue() -> dict[int, dict]:
    """route id -> weather, town, family, device type, read from the route XML and the layout files."""
    out = {}
    for el in ET.parse(ROUTES).getroot().findall("route"):
        layout_id = el.find("scenarios/scenario/layout").get("value")
        layout = json.loads((LAYOUTS / f"{layout_id}.json").read_text())
        out[int(el.get("id"))] = {"weather": el.find("scenarios/scenario/weather_id").get("value"),
                                  "town": layout["town"], "family": layout["family"],
                                  "device_type": layout["device_type"], "layout": layout_id}
    return out


def test_mini_ids_exist_and_follow_the_rule():
    routes = catalogue()
    ids = subset_reference.read_subset(MINI)
    assert len(ids) == len(set(ids)), "duplicate route ids"
    assert set(ids) <= set(routes), f"not in the route file: {sorted(set(ids) - set(routes))}"
    assert ids == [r for r in sorted(routes) if r % 10 == 0], "mini.txt is not every tenth route id"
    assert 20 <= len(ids) <= 28
    assert len({routes[i]["layout"] for i in ids}) == len(ids), "a layout appears twice"


@pytest.mark.parametrize("field", ["family", "town", "weather", "device_type"])
def test_mini_covers_the_catalogue(field):
    routes = catalogue()
    ids = subset_reference.read_subset(MINI)
    everything = {r[field] for r in routes.values()}
    covered = {routes[i][field] for i in ids}
    assert covered == everything, f"mini misses {field} {sorted(everything - covered)}"


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_make_bench_subset_runs_only_those_routes():
    out = subprocess.run(["make", "-n", "bench", "SUBSET=mini", "AGENT=expert"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    ids = MINI.read_text().strip()
    assert f"--route-ids {ids}" in out
    assert "--out results/expert_mini" in out
    full = subprocess.run(["make", "-n", "bench", "AGENT=expert"], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout
    assert "--route-ids" not in full and "--out results/expert\n" in full


def test_readme_mini_table_matches_the_reference_runs():
    """The README's subset table is what benchmarks/subset_reference.py computes from results/reference/."""
    readme = (ROOT / "README.md").read_text()
    assert subset_reference.BEGIN in readme and subset_reference.END in readme
    shown = readme.split(subset_reference.BEGIN)[1].split(subset_reference.END)[0].strip()
    expected = subset_reference.table(ROOT / "results" / "reference", subset_reference.read_subset(MINI), ROUTES)
    assert shown == expected, ("README's mini table is out of date: run "
                               "`python benchmarks/subset_reference.py --readme README.md`")
