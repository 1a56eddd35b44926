"""CarlaDataProvider with the class methods agents call (wzbench stand-in; world state: MAP track only).

get_world(), get_map(), get_hero_actor(), get_location / get_transform / get_velocity (speed in m/s, as
scenario_runner) of an actor, get_all_actors(), get_actors(), get_actor_by_id(), is_sync_mode(). The map is a
real ``carla.Map`` of the layout's OpenDRIVE (the same text as the ``sensor.opendrive_map`` sensor).
"""
from __future__ import annotations

import math

from wzbench.lbcompat.world import WORLD


class CarlaDataProvider:
    @staticmethod
    def get_world():
        WORLD.require("CarlaDataProvider.get_world()")
        return WORLD

    @staticmethod
    def get_map(world=None):
        return WORLD.get_map()

    @staticmethod
    def get_hero_actor():
        return WORLD.hero()

    @staticmethod
    def get_location(actor):
        return actor.get_location()

    @staticmethod
    def get_transform(actor):
        return actor.get_transform()

    @staticmethod
    def get_velocity(actor) -> float:
        v = actor.get_velocity()
        return math.hypot(v.x, v.y)

    @staticmethod
    def get_all_actors():
        return WORLD.get_actors()

    @staticmethod
    def get_actors():
        return [(a.id, a) for a in WORLD.get_actors()]

    @staticmethod
    def get_actor_by_id(actor_id):
        return WORLD.get_actor(actor_id)

    @staticmethod
    def is_sync_mode() -> bool:
        return True

    @staticmethod
    def get_client():
        raise RuntimeError("wzbench has no CARLA server: CarlaDataProvider.get_client() is not available")
