"""wzbench.sim: compile a Layout into a World (highway-env road graph, pymunk contacts, traffic, rendering).

Public API (docs/contracts.md, World section)::

    world = wzbench.sim.compile(layout, seed, traffic=True)
    events = world.step(Control(throttle, steer, brake))

The names below load on first use, so importing a light submodule (``wzbench.sim.vehicle``: the ego's
published parameters) does not bring in highway-env and pymunk.
"""
import importlib

_EXPORTS = {"TrafficVehicle": "wzbench.sim.traffic", "EgoState": "wzbench.sim.vehicle",
            "turning_radius": "wzbench.sim.vehicle", "DT": "wzbench.sim.world", "ContactEvent": "wzbench.sim.world",
            "DeviceArrays": "wzbench.sim.world", "World": "wzbench.sim.world", "compile": "wzbench.sim.world"}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'wzbench.sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
