"""The closed-loop catalogue: 76 layouts (12 per town01-05, 16 in town10) x 3 weathers = 228 routes.

`build_catalogue(out_dir)` is deterministic: the same code writes byte-identical files.
"""
from __future__ import annotations

from pathlib import Path

from wzbench.errors import InputError
from wzbench.scenarios import model as M
from wzbench.scenarios.layout_io import atomic_write_text, layout_to_json
from wzbench.scenarios.recipes import build_layout

CATALOGUE_SEED = 2026
# families per town (work-zone-geometry.md sec. 5-6; paper Table S-A3 for town01)
TOWN_FAMILIES: dict[str, list[tuple[str, int]]] = {
    "town01": [("merge_detour_return", 4), ("open_lane_straight", 3), ("straight_within_lane", 2),
               ("lane_shift_return", 1), ("fork", 2)],
    "town02": [("merge_detour_return", 4), ("lane_shift_return", 3), ("straight_within_lane", 2),
               ("open_lane_straight", 3)],
    "town03": [("lane_closure_merge", 4), ("lane_shift_return", 2), ("merge_detour_return", 2), ("fork", 2),
               ("open_lane_straight", 2)],
    "town04": [("lane_closure_merge", 4), ("exit_ramp", 4), ("lane_shift_return", 2), ("straight_within_lane", 2)],
    "town05": [("lane_closure_merge", 3), ("merge_detour_return", 3), ("exit_ramp", 2), ("fork", 2),
               ("open_lane_straight", 2)],
    "town10": [("lane_closure_merge", 5), ("lane_shift_return", 3), ("merge_detour_return", 3),
               ("open_lane_straight", 2), ("straight_within_lane", 2), ("fork", 1)],
}
MAX_ATTEMPTS = 50


def catalogue_plan() -> list[tuple[str, str, int]]:
    """(town, family, k) in catalogue order; k counts layouts of the family within the town from 1."""
    plan = []
    for town in M.TOWNS:
        for family, count in TOWN_FAMILIES[town]:
            plan += [(town, family, k + 1) for k in range(count)]
    return plan


def layout_seed(index: int, attempt: int) -> int:
    return CATALOGUE_SEED * 100_000 + index * 100 + attempt


def build_catalogue_layouts(base_seed: int | None = None) -> list[M.Layout]:
    """Generate the 76 layouts. Each layout uses the first seed whose draw passes the validator.

    The device type of layout k cycles through the nine types so that all of them appear.
    """
    layouts = []
    for index, (town, family, k) in enumerate(catalogue_plan()):
        device_type = M.DEVICE_TYPES[(index * 4) % len(M.DEVICE_TYPES)]
        for attempt in range(MAX_ATTEMPTS):
            seed = layout_seed(index, attempt) if base_seed is None else base_seed * 100_000 + index * 100 + attempt
            try:
                layout = build_layout(town, family, seed, layout_id=f"{town}_{family}_{k:02d}", index=index,
                                      device_type=device_type)
                break
            except InputError:
                continue
        else:
            raise RuntimeError(f"no valid draw for {town} {family} {k} in {MAX_ATTEMPTS} attempts")
        layouts.append(layout)
    return layouts


def write_catalogue(out_dir: str | Path, layouts: list[M.Layout], atlas: bool = True) -> None:
    from wzbench.scenarios.routes_xml import routes_to_xml

    out = Path(out_dir)
    (out / "layouts").mkdir(parents=True, exist_ok=True)
    for layout in layouts:
        atomic_write_text(out / "layouts" / f"{layout.layout_id}.json", layout_to_json(layout))
    atomic_write_text(out / "workzoneplan228.xml", routes_to_xml(layouts))
    if atlas:
        from wzbench.scenarios.atlas import render_atlas

        (out / "atlas").mkdir(parents=True, exist_ok=True)
        for layout in layouts:
            render_atlas(layout, out / "atlas" / f"{layout.layout_id}.png")


def counts_markdown(layouts: list[M.Layout]) -> str:
    """Per-town x per-family layout counts and per-device-type counts, as Markdown tables."""
    fams = list(M.FAMILIES)
    lines = ["| town | " + " | ".join(fams) + " | layouts | routes |", "|---" * (len(fams) + 3) + "|"]
    for town in M.TOWNS:
        row = [sum(1 for lay in layouts if lay.town == town and lay.family == f) for f in fams]
        n = sum(row)
        lines.append(f"| {town} | " + " | ".join(str(v) for v in row) + f" | {n} | {3 * n} |")
    tot = [sum(1 for lay in layouts if lay.family == f) for f in fams]
    lines.append("| **all** | " + " | ".join(str(v) for v in tot) + f" | {len(layouts)} | {3 * len(layouts)} |")
    lines += ["", "| device type | layouts using it | devices placed |", "|---|---|---|"]
    for dtype in M.DEVICE_TYPES:
        using = sum(1 for lay in layouts if any(d.type == dtype for d in lay.devices))
        placed = sum(1 for lay in layouts for d in lay.devices if d.type == dtype)
        lines.append(f"| {dtype} | {using} | {placed} |")
    return "\n".join(lines)
