"""The privileged view of the MAP track, apart from the sensor contract: the GroundTruth snapshot a MAP-track agent
receives (wzbench.privileged seals it) and helpers over the layout it holds."""
from __future__ import annotations

import numpy as np

from wzbench.privileged import GroundTruth  # noqa: F401  (the ground-truth sensor's data: part of this API)
from wzbench.speed_limits import speed_limits


def posted_speed_limits(layout, points) -> np.ndarray:
    """Posted speed (m/s) at each point: the work-zone speed inside the zone span, the road's elsewhere (the
    same per-point limits the runner's route timeout uses). For MAP-track agents, which hold the layout."""
    return speed_limits(layout, points)


def route_option(layout):
    """The layout's trajectory option for its route command: the option whose command matches the route's
    turn command (LEFT / RIGHT / STRAIGHT), else the route's own option."""
    options = {o.option_id: o for o in layout.trajectory_options}
    turns = [c for _, c in layout.route.commands if c in ("LEFT", "RIGHT", "STRAIGHT")]
    if turns:
        matching = [o for o in layout.trajectory_options if o.command == turns[-1]]
        if len(matching) == 1:
            return matching[0]
    return options[layout.route.option_id]
