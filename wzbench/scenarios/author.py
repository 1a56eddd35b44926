"""`wzbench scenarios author`: layout specs -> layouts, a route file, atlas pictures and OpenDRIVE maps.

Route ids are 3 x index + weather number (wzbench.scenarios.routes_xml). Specs that all give an `index` keep it;
otherwise layouts are indexed in layout-id order, so the order of the files on the command line does not matter.
"""
from __future__ import annotations

from pathlib import Path

from wzbench.errors import InputError
from wzbench.scenarios import model as M
from wzbench.scenarios.layout_io import atomic_write_text, layout_to_json, load_layout
from wzbench.scenarios.spec import LayoutSpec, build_from_spec, load_spec

SPEC_SUFFIXES = (".json", ".yaml", ".yml")


def spec_files(paths: list[str]) -> list[Path]:
    """Spec files named directly or found (*.json, *.yaml, *.yml) in the folders named."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix.lower() in SPEC_SUFFIXES)
            if not found:
                raise InputError(str(p), "<folder>", "no layout specs (*.json, *.yaml, *.yml) here")
            out += found
        elif p.is_file():
            out.append(p)
        else:
            raise InputError(str(p), "<path>", "no such spec file or folder")
    return out


def assign_indices(specs: list[LayoutSpec]) -> list[tuple[LayoutSpec, int]]:
    """(spec, index) in index order; InputError for duplicate ids (case-insensitive) or indices."""
    seen: dict[str, str] = {}
    for s in specs:
        key = s.layout_id.lower()
        if key in seen:
            raise InputError(s.source, "layout_id", f"{s.layout_id!r} is already used by {seen[key]} (allowed: a "
                                                    "name unique in the set, ignoring case)")
        seen[key] = s.source
    given = [s for s in specs if s.index is not None]
    if given and len(given) != len(specs):
        s = next(s for s in specs if s.index is None)
        raise InputError(s.source, "index", "some specs of the set give an index and this one does not (allowed: "
                                            "all or none)")
    if given:
        used: dict[int, str] = {}
        for s in specs:
            if s.index in used:
                raise InputError(s.source, "index", f"{s.index} is already used by {used[s.index]}")
            used[s.index] = s.source
        return sorted(((s, s.index) for s in specs), key=lambda t: t[1])
    return [(s, k) for k, s in enumerate(sorted(specs, key=lambda s: s.layout_id))]


def author(paths: list[str], out_dir: str | Path, weathers: tuple[str, ...] = M.WEATHER_IDS,
           atlas: bool = True) -> tuple[list[Path], Path]:
    """Compile specs into `out_dir`; returns (layout files, route file). Nothing is written unless every spec
    compiles."""
    from wzbench.scenarios.opendrive import write_all
    from wzbench.scenarios.routes_xml import routes_to_xml

    specs = [load_spec(f) for f in spec_files(paths)]
    layouts = [build_from_spec(s, index=k) for s, k in assign_indices(specs)]
    out = Path(out_dir)
    files = [out / "layouts" / f"{lay.layout_id}.json" for lay in layouts]
    for lay, f in zip(layouts, files):
        atomic_write_text(f, layout_to_json(lay))
    routes_file = out / "routes.xml"
    atomic_write_text(routes_file, routes_to_xml(layouts, weathers))
    write_all([load_layout(f) for f in files], out / "opendrive")  # from the files as stored
    if atlas:
        from wzbench.scenarios.atlas import render_atlas

        for lay in layouts:
            (out / "atlas").mkdir(parents=True, exist_ok=True)
            render_atlas(lay, out / "atlas" / f"{lay.layout_id}.png")
    return files, routes_file
