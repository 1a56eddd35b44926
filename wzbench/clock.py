"""The simulation clock, defined once: every world tick is DT seconds, TICK_HZ ticks per second."""
from __future__ import annotations

TICK_HZ = 20.0
DT = 0.05  # s, 1 / TICK_HZ
