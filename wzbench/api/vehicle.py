"""The ego vehicle's published parameters (the kinematic bicycle and powertrain of docs/sim.md): dimensions,
steering limit and the throttle / brake model, for controllers that invert it (agents/control.py)."""
from __future__ import annotations

from wzbench.sim.vehicle import (AERO, A_MAX, B_MAX, ENGINE_BRAKE, HAND_BRAKE, L_REAR, LENGTH, MASS, MAX_STEER,
                                 P_OVER_M, REVERSE_A_MAX, REVERSE_V_MAX, ROLL, WHEELBASE, WIDTH)

__all__ = ["AERO", "A_MAX", "B_MAX", "ENGINE_BRAKE", "HAND_BRAKE", "L_REAR", "LENGTH", "MASS", "MAX_STEER",
           "P_OVER_M", "REVERSE_A_MAX", "REVERSE_V_MAX", "ROLL", "WHEELBASE", "WIDTH"]
