"""wzbench stand-in for leaderboard.utils."""
