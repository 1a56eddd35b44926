"""Agents that plug into wzbench through `wzbench.agent` (resolved by name through its registry)."""
