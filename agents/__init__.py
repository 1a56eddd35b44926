"""Agents that plug into wzbench through `wzbench.api` (resolved by name through wzbench.api.registry)."""
