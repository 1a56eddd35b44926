"""wzbench stand-in for the CARLA leaderboard package (wzbench/lbcompat)."""
