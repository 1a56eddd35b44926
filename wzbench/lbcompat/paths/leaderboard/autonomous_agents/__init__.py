"""Old wzbench path, kept as an alias of leaderboard.autoagents."""
