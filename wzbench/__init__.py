"""wzbench: closed-loop benchmark for autonomous driving in road work zones."""
from wzbench import pins as _pins

_pins.apply()  # before anything imports NumPy or torch (wzbench.pins)

__version__ = "0.1.0"
PROTOCOL = "wzbench-v2"  # v2: points passed only from within 15 m; the other fork branch is not a route lane
SEED_NAMESPACE = "wzbench-v1"  # route seeds: unchanged by protocol revisions that change only the scoring


def _register_envs() -> None:
    """Register the gymnasium env ``wzbench/WorkZone-v0`` (see wzbench.envs); not in an agent's host process
    (wzbench.agenthost), which has no use for it and starts 0.15 s sooner without gymnasium."""
    import os

    if os.environ.get("WZBENCH_AGENT_HOST"):
        return
    try:
        import gymnasium
    except ImportError:  # gymnasium is a dependency; stay importable without it
        return
    if "wzbench/WorkZone-v0" not in gymnasium.registry:
        gymnasium.register(id="wzbench/WorkZone-v0", entry_point="wzbench.envs:WorkZoneEnv")


_register_envs()
