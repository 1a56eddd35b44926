"""Kept for code written before ``wzbench.api``: re-exports the agent API under its old module name.

New code imports from ``wzbench.api`` (or its modules: contract, sensors, observation, route_plan, frames,
map_track, config, registry); nothing inside wzbench or agents/ imports this module.
"""
from wzbench.api import *  # noqa: F401,F403
from wzbench.api import __all__  # noqa: F401
from wzbench.control import Control  # noqa: F401  (was importable from here)
from wzbench.privileged import read_only  # noqa: F401  (was importable from here)
