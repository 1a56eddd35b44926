"""wzbench: closed-loop benchmark for autonomous driving in road work zones."""

__version__ = "0.1.0"
PROTOCOL = "wzbench-v1"
