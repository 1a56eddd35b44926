"""wzbench stand-in for srunner.scenariomanager."""
