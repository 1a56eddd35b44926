"""Alias of leaderboard.autoagents.autonomous_agent (the path wzbench used before)."""
from leaderboard.autoagents.autonomous_agent import AutonomousAgent, Track  # noqa: F401
