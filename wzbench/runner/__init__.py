"""Closed-loop runner: tick loop, criteria, scores, records, executors (docs/running.md)."""
