"""The folder put on ``sys.path`` (wzbench.lbcompat.install): only the stand-in ``leaderboard`` and ``srunner``."""
