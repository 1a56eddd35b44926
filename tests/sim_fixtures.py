"""Small synthetic layouts for the simulator tests (built with the model dataclasses)."""
from __future__ import annotations

import copy

from wzbench.scenarios import model as M
from wzbench.sim.synthetic import closure_layout, curved_layout  # noqa: F401  (re-exported)


def single_object_layout(kind: str = "traffic_cone", x: float = 40.0, y: float = 9.0, prop: bool = False):
    """The closure road with no work zone objects but one device (or prop) in the right lane at (x, y)."""
    lay = closure_layout(n_traffic=0, with_barrier=False)
    lay = copy.deepcopy(lay)
    lay.devices, lay.props = [], []
    if prop:
        lay.props = [M.Prop(500, kind, x, y, 0.0, 0.5, 0.5, 1.8)]
    else:
        h, w, ln = M.DEVICE_SIZES[kind]
        lay.devices = [M.Device(7, kind, x, y, 0.0, ln, w, h, "work_space")]
    lay.work_zone.closed_area = []
    lay.traffic = []
    return lay


def traffic_layout(specs):
    lay = copy.deepcopy(closure_layout(n_traffic=0))
    lay.traffic = [M.TrafficSpec(*s) for s in specs]
    return lay
