"""CARLA PythonAPI's `agents.navigation` namespace (only RoadOption), so leaderboard agents that import
`agents.navigation.local_planner.RoadOption` run inside wzbench (our package is also called `agents`)."""
