"""TF++'s controller (TransFuser / TransFuser++ style), not the BF++ controller.

Lateral: aim point on the predicted path at a speed-dependent lookahead (arc length along the checkpoints),
angle = atan2(y, x) in the vehicle frame (x forward, y right; + = right), normalised by 90 deg like TransFuser,
steer = clip(PID(angle), -1, 1) with TransFuser's turn gains (K_P 1.25, K_I 0.75, K_D 0.3, window 20).
Longitudinal: desired speed = the expected target speed of the predicted class distribution; brake (1.0) when
desired < BRAKE_SPEED or speed > BRAKE_RATIO x desired; else throttle = clip(PID(clip(desired - speed, 0,
CLIP_DELTA)), 0, MAX_THROTTLE) with TransFuser's speed gains (K_P 5, K_I 0.5, K_D 1, window 20).
The PID's integral is the mean of the error window and its derivative the last difference (TransFuser's PID).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np


class PIDController:
    def __init__(self, k_p: float = 1.0, k_i: float = 0.0, k_d: float = 0.0, n: int = 20):
        self.k_p, self.k_i, self.k_d = k_p, k_i, k_d
        self.window: deque = deque([0.0] * n, maxlen=n)

    def step(self, error: float) -> float:
        self.window.append(float(error))
        integral = float(np.mean(self.window)) if len(self.window) >= 2 else 0.0
        derivative = self.window[-1] - self.window[-2] if len(self.window) >= 2 else 0.0
        return self.k_p * error + self.k_i * integral + self.k_d * derivative

    def reset(self) -> None:
        self.window.extend([0.0] * self.window.maxlen)


class TFPPController:
    TURN = (1.25, 0.75, 0.3, 20)
    SPEED = (5.0, 0.5, 1.0, 20)
    LOOKAHEAD_GAIN = 0.5  # s: lookahead = clip(gain * speed + offset, min, max) m
    LOOKAHEAD_OFFSET = 3.0
    LOOKAHEAD_MIN, LOOKAHEAD_MAX = 4.0, 10.0
    BRAKE_SPEED = 0.4
    BRAKE_RATIO = 1.1
    CLIP_DELTA = 0.25
    MAX_THROTTLE = 0.75

    def __init__(self):
        self.turn = PIDController(*self.TURN)
        self.speed = PIDController(*self.SPEED)

    @classmethod
    def lookahead(cls, speed: float) -> float:
        return min(cls.LOOKAHEAD_MAX, max(cls.LOOKAHEAD_MIN, cls.LOOKAHEAD_GAIN * speed + cls.LOOKAHEAD_OFFSET))

    @staticmethod
    def aim_point(path, distance: float) -> np.ndarray:
        """Point `distance` m of arc along the checkpoints, starting from the ego (origin)."""
        p = np.vstack([[0.0, 0.0], np.asarray(path, dtype=float).reshape(-1, 2)])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        d = min(distance, float(s[-1]))
        return np.array([np.interp(d, s, p[:, 0]), np.interp(d, s, p[:, 1])])

    def steer(self, path, speed: float) -> float:
        aim = self.aim_point(path, self.lookahead(speed))
        angle = math.atan2(aim[1], max(aim[0], 1e-3)) / (math.pi / 2)
        return float(np.clip(self.turn.step(angle), -1.0, 1.0))

    def longitudinal(self, desired: float, speed: float) -> tuple[float, float]:
        brake = desired < self.BRAKE_SPEED or speed > self.BRAKE_RATIO * max(desired, 1e-6)
        delta = float(np.clip(desired - speed, 0.0, self.CLIP_DELTA))
        throttle = float(np.clip(self.speed.step(delta), 0.0, self.MAX_THROTTLE))
        if brake:
            return 0.0, 1.0
        return throttle, 0.0

    def control(self, path, desired: float, speed: float) -> tuple[float, float, float]:
        """(throttle, steer, brake)."""
        steer = self.steer(path, speed)
        throttle, brake = self.longitudinal(desired, speed)
        return throttle, steer, brake
