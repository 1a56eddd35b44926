"""wzbench stand-in for scenario_runner's srunner package."""
