"""Closed-loop runner: tick loop, criteria, scores, records, executors (spec/closed-loop-metrics.md)."""
