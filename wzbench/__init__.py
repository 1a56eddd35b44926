"""wzbench: closed-loop benchmark for autonomous driving in road work zones."""

__version__ = "0.1.0"
PROTOCOL = "wzbench-v1"


def _register_envs() -> None:
    """Register the gymnasium env ``wzbench/WorkZone-v0`` (see wzbench.envs)."""
    try:
        import gymnasium
    except ImportError:  # gymnasium is a dependency; stay importable without it
        return
    if "wzbench/WorkZone-v0" not in gymnasium.registry:
        gymnasium.register(id="wzbench/WorkZone-v0", entry_point="wzbench.envs:WorkZoneEnv")


_register_envs()
