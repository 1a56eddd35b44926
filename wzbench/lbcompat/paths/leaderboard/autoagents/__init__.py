"""wzbench stand-in for leaderboard.autoagents."""
