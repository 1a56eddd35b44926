"""CARLA PythonAPI's `agents.navigation` namespace as leaderboard agents use it (local_planner.RoadOption,
global_route_planner.GlobalRoutePlanner, basic_agent.BasicAgent), inside wzbench's own `agents` package."""
