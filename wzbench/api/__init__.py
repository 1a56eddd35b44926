"""The public API an agent is written against (docs/contracts.md); one job per module:

- ``wzbench.api.contract``: the :class:`Agent` protocol the loader checks, :class:`BaseAgent`, track / rate / provenance
- ``wzbench.api.sensors``: tracks, sensor types, :class:`SensorSpec` and :func:`validate_sensors`
- ``wzbench.api.observation``: :class:`Observation`, sensor id -> (frame, data)
- ``wzbench.api.route_plan``: :class:`RoutePlan` (the global plan) and :class:`RouteTracker`
- ``wzbench.api.frames``: world <-> ego and world <-> GNSS / compass
- ``wzbench.api.map_track``: the MAP track's privileged view (GroundTruth, speed limits, the route's option)
- ``wzbench.api.config``: the agent's one config dict (defaults < --agent-config < documented overrides)
- ``wzbench.api.registry``: agent names -> :class:`AgentSpec`
- ``wzbench.api.vehicle``: the ego's published parameters (dimensions, steering, powertrain) for controllers

Write ``from wzbench.api import BaseAgent, SensorSpec, CAMERA`` (``wzbench.agent`` re-exports the same names for
code written before this package).
"""
from wzbench.api.config import check_config_keys, merge_agent_config, parse_agent_config
from wzbench.api.contract import (Agent, BaseAgent, construct_agent, contract_problem, decision_every, provenance_of,
                                  track_of)
from wzbench.api.frames import (EARTH_RADIUS, compass_from_yaw, ego_to_world, gnss_to_xy, world_to_ego, xy_to_gnss,
                                yaw_from_compass)
from wzbench.api.map_track import GroundTruth, posted_speed_limits, route_option
from wzbench.api.observation import Observation
from wzbench.api.registry import ALIASES, REGISTRY, AgentSpec, resolve_agent
from wzbench.api.route_plan import (COMMAND_NAMES, COMMANDS, PLAN_SPACING_M, RoutePlan, RouteTracker, dense_commands,
                                    make_route_plan, snap_to_map_lanes)
from wzbench.api.sensors import (CAMERA, GNSS, GROUND_TRUTH, IMU, LIDAR, MAP, MAX_CAMERA_PX, OPENDRIVE_MAP, RADAR,
                                 RENDERED_TYPES, SENSOR_TYPES, SENSORS, SPEEDOMETER, TRACKS, SensorError, SensorSpec,
                                 leaderboard_rules, validate_sensors)

__all__ = [
    "check_config_keys", "merge_agent_config", "parse_agent_config",
    "Agent", "BaseAgent", "construct_agent", "contract_problem", "decision_every", "provenance_of", "track_of",
    "EARTH_RADIUS", "compass_from_yaw", "ego_to_world", "gnss_to_xy", "world_to_ego", "xy_to_gnss", "yaw_from_compass",
    "GroundTruth", "posted_speed_limits", "route_option",
    "Observation",
    "ALIASES", "REGISTRY", "AgentSpec", "resolve_agent",
    "COMMAND_NAMES", "COMMANDS", "PLAN_SPACING_M", "RoutePlan", "RouteTracker", "dense_commands", "make_route_plan",
    "snap_to_map_lanes",
    "CAMERA", "GNSS", "GROUND_TRUTH", "IMU", "LIDAR", "MAP", "MAX_CAMERA_PX", "OPENDRIVE_MAP", "RADAR",
    "RENDERED_TYPES", "SENSOR_TYPES", "SENSORS", "SPEEDOMETER", "TRACKS", "SensorError", "SensorSpec",
    "leaderboard_rules", "validate_sensors",
]
