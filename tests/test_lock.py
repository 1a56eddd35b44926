"""The install is the lock: `make install` installs requirements.lock exactly, and the lock honours pyproject."""
import re
import sysconfig
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"
NOT_LOCKED = {"wzbench", "pip"}  # the project itself (editable) and the installer (pinned in the Makefile)


def locked() -> dict[str, str]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9_.\-]+)==(\S+)", line)
        if m:
            pins[canonicalize_name(m.group(1))] = m.group(2)
    return pins


def test_the_environment_is_exactly_the_lock():
    # the environment's own site-packages only: imported packages may add folders of vendored copies to sys.path
    # (ray's thirdparty_files holds colorama and psutil), which are not installed distributions
    site = sorted({sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]})
    installed = {canonicalize_name(d.metadata["Name"]): d.version for d in metadata.distributions(path=site)}
    installed = {k: v for k, v in installed.items() if k not in NOT_LOCKED}
    pins = locked()
    assert sorted(set(installed) - set(pins)) == [], "installed but not in the lock (make lock, then make install)"
    assert sorted(set(pins) - set(installed)) == [], "in the lock but not installed (make install)"
    assert {k: v for k, v in installed.items() if pins[k] != v} == {}


def test_the_lock_satisfies_every_range_of_pyproject():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"]) + [r for extra in project["optional-dependencies"].values() for r in extra]
    pins = locked()
    for text in reqs:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is not in requirements.lock (run make lock)"
        assert req.specifier.contains(pins[name], prereleases=True), f"lock {name}=={pins[name]} breaks {text}"
