"""What a run was made with: code, catalogue, weights, packages, machine and pins (results.json `provenance`).

:func:`run_provenance` is written into every results.json and summary.json. `--resume` refuses a folder whose
catalogue hash or weights differ from this run's (:func:`resume_conflict`); `wzbench compare` warns when two runs
differ in anything but their agents (:func:`differences`).
"""
from __future__ import annotations

import hashlib
import platform
import re
import subprocess
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

from wzbench import __version__, pins
from wzbench.filecache import file_sha256
from wzbench.scenarios.layout_io import layout_path, layouts_dir_of

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"
CPU_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni", "amx_tile")
AGENT_KEYS = ("weights",)  # what differs between two agents by design: not a warning in a comparison


def catalogue_sha256(routes_file: str | Path, layouts_dir: str | Path | None = None) -> str:
    """sha256 over the route file's bytes and, in id order, each layout id it names and that layout file's bytes
    (a missing layout file counts as empty: the run refuses it anyway). Layouts are read from `layouts_dir`
    (default: the route file's `layouts/` folder)."""
    routes_file = Path(routes_file)
    h = hashlib.sha256(routes_file.read_bytes())
    ids = sorted({el.get("value") for el in ET.parse(routes_file).getroot().iter("layout") if el.get("value")})
    root = Path(layouts_dir) if layouts_dir is not None else layouts_dir_of(routes_file)
    for lid in ids:
        path = layout_path(lid, root, str(routes_file), "layout")
        h.update(lid.encode() + b"\0")
        h.update(path.read_bytes() if path.is_file() else b"")
    return h.hexdigest()


def git_state(root: Path = ROOT) -> dict:
    """{"revision": commit or None, "dirty": bool or None} of the checkout wzbench runs from."""
    def git(*args):
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
        return out.stdout.strip() if out.returncode == 0 else None

    try:
        rev = git("rev-parse", "HEAD")
        status = git("status", "--porcelain", "--untracked-files=no") if rev else None
    except (OSError, subprocess.SubprocessError):
        rev = status = None
    return {"revision": rev, "dirty": None if status is None else bool(status)}


def locked_names() -> list[str]:
    """The package names of requirements.lock (every installed distribution when it is not there)."""
    if LOCK.is_file():
        return sorted({m.group(1).lower() for m in re.finditer(r"^([A-Za-z0-9_.\-]+)==", LOCK.read_text(), re.M)})
    return sorted({d.metadata["Name"].lower() for d in metadata.distributions()})


def package_versions() -> dict[str, str | None]:
    out = {}
    for name in locked_names():
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def cpu_info() -> dict:
    model, flags = None, set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if model is None and line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
            elif line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pass
    return {"model": model or platform.processor() or None, "machine": platform.machine(),
            "flags": [f for f in CPU_FLAGS if f in flags]}


def run_provenance(routes_file: str | Path, weights: list[str | Path] = (),
                   layouts_dir: str | Path | None = None) -> dict:
    """The provenance object of a run over `routes_file` (layouts in `layouts_dir`, default the route file's
    `layouts/`) by an agent driving with the files `weights`."""
    return {
        "wzbench_version": __version__,
        "git": git_state(),
        "catalogue_sha256": catalogue_sha256(routes_file, layouts_dir),
        "weights": {Path(w).name: file_sha256(w) for w in weights},
        "python": platform.python_version(),
        "packages": package_versions(),
        "platform": platform.platform(),
        "cpu": cpu_info(),
        "pins": pins.effective(),
    }


def resume_conflict(old: dict | None, new: dict) -> str | None:
    """Why a folder written with provenance `old` cannot be resumed by a run with `new` (None: it can; a folder
    written before provenance existed has none and is accepted): another catalogue, other weights, or the
    machine pins on for one and off for the other (records from other kernels in one file)."""
    if not old:
        return None
    if old.get("catalogue_sha256") != new.get("catalogue_sha256"):
        return (f"was written with catalogue {str(old.get('catalogue_sha256'))[:12]}, this run has "
                f"{new['catalogue_sha256'][:12]} (layouts or route file changed)")
    if old.get("weights") != new.get("weights"):
        return f"was written with weights {old.get('weights')}, this run has {new.get('weights')}"
    was, now = (old.get("pins") or {}).get("pinned"), (new.get("pins") or {}).get("pinned")
    if was is not None and now is not None and was != now:
        return (f"was written with the machine pins {'on' if was else 'off'}, this run has them "
                f"{'on' if now else 'off'} (docs/reproducibility.md)")
    return None


def differences(a: dict | None, b: dict | None) -> list[str]:
    """One line per provenance field in which two runs differ (agent-specific fields excepted)."""
    if not a or not b:
        missing = [name for name, p in (("A", a), ("B", b)) if not p]
        return [f"run {' and '.join(missing)} records no provenance"]
    out = []
    for key in sorted(set(a) | set(b)):
        if key in AGENT_KEYS or a.get(key) == b.get(key):
            continue
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            keys = sorted(k for k in set(va) | set(vb) if va.get(k) != vb.get(k))
            shown = ", ".join(f"{k}: {va.get(k)} vs {vb.get(k)}" for k in keys[:4])
            out.append(f"{key} differs ({shown}{', ...' if len(keys) > 4 else ''})")
        else:
            out.append(f"{key} differs ({va} vs {vb})")
    return out


def isolation_of(provenance) -> str:
    """Where a run's agent ran (`provenance.isolation`: sandbox, process, none), or "unrecorded" for runs made
    before the agent host existed (their agents ran in the judge's process)."""
    value = provenance.get("isolation") if isinstance(provenance, dict) else None
    return str(value) if value else "unrecorded"


def isolation_warning(name: str, provenance) -> str | None:
    """A warning for a run whose agent shared the judge's process by choice (`--isolation none`), else None."""
    if isolation_of(provenance) == "none":
        return (f"{name}: made with --isolation none: its agent ran in the judge's process, where its code could "
                "reach its score (debugging only)")
    return None
