"""wzbench.sim: compile a Layout into a World (highway-env road graph, pymunk contacts, traffic, rendering).

Public API (docs/contracts.md, World section)::

    world = wzbench.sim.compile(layout, seed, traffic=True)
    events = world.step(Control(throttle, steer, brake))
"""
from wzbench.sim.traffic import TrafficVehicle
from wzbench.sim.vehicle import EgoState, turning_radius
from wzbench.sim.world import DT, ContactEvent, DeviceArrays, World, compile

__all__ = ["DT", "ContactEvent", "DeviceArrays", "EgoState", "TrafficVehicle", "World", "compile",
           "turning_radius"]
