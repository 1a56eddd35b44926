"""The road reference line (straight and arc pieces) and lateral offset profiles along it.

Recipes build a layout in the road frame (station `s` along the reference line, offset `d` to the right)
and map it to world coordinates here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wzbench.geometry import resample
from wzbench.scenarios.model import RefSegment


class ReferenceLine:
    """Exact pose along a chain of straight / constant-curvature pieces."""

    def __init__(self, segments: list[RefSegment], origin=(0.0, 0.0, 0.0)):
        self.segments = list(segments)
        x, y, yaw = float(origin[0]), float(origin[1]), np.radians(float(origin[2]))
        starts = []
        s = 0.0
        for seg in self.segments:
            starts.append((s, x, y, yaw))
            x, y, yaw = self._advance(x, y, yaw, seg.length, seg.curvature)
            s += seg.length
        self._starts = np.array(starts, dtype=float)
        self.length = s

    @staticmethod
    def _advance(x, y, yaw, u, k):
        u = np.asarray(u, dtype=float)
        if abs(k) < 1e-12:
            return x + u * np.cos(yaw), y + u * np.sin(yaw), yaw + 0.0 * u
        yaw1 = yaw + k * u
        return x + (np.sin(yaw1) - np.sin(yaw)) / k, y - (np.cos(yaw1) - np.cos(yaw)) / k, yaw1

    def pose(self, s):
        """(x, y, yaw) arrays at stations s (clamped to [0, length])."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        idx = np.clip(np.searchsorted(self._starts[:, 0], s, side="right") - 1, 0, len(self.segments) - 1)
        x = np.empty_like(s)
        y = np.empty_like(s)
        yaw = np.empty_like(s)
        for i, seg in enumerate(self.segments):
            m = idx == i
            if not np.any(m):
                continue
            s0, x0, y0, yaw0 = self._starts[i]
            x[m], y[m], yaw[m] = self._advance(x0, y0, yaw0, s[m] - s0, seg.curvature)
        return x, y, yaw

    def curvature(self, s):
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        idx = np.clip(np.searchsorted(self._starts[:, 0], s, side="right") - 1, 0, len(self.segments) - 1)
        return np.array([seg.curvature for seg in self.segments])[idx]

    def to_world(self, s, d) -> np.ndarray:
        """World points (N, 2) for stations s and right-positive offsets d."""
        s, d = np.broadcast_arrays(np.asarray(s, dtype=float), np.asarray(d, dtype=float))
        x, y, yaw = self.pose(s)
        return np.column_stack([x - d * np.sin(yaw), y + d * np.cos(yaw)])

    def heading(self, s) -> np.ndarray:
        return self.pose(s)[2]

    def sections(self, s0: float, s1: float):
        """Pieces (kind, s_a, s_b, curvature) of the reference covering [s0, s1]."""
        out = []
        for (start, *_), seg in zip(self._starts, self.segments):
            a, b = max(s0, start), min(s1, start + seg.length)
            if b - a > 1e-6:
                out.append(("straight" if abs(seg.curvature) < 1e-12 else "arc", a, b, seg.curvature))
        return out


@dataclass
class Profile:
    """Lateral offset d(s) through knots; each interval is `linear` (a taper) or `smooth` (smoothstep).

    Outside the knots the end values hold.
    """

    knots: list[tuple[float, float]]
    modes: list[str] | None = None

    def __post_init__(self):
        self.knots = sorted((float(s), float(d)) for s, d in self.knots)
        if self.modes is None:
            self.modes = ["smooth"] * (len(self.knots) - 1)
        if len(self.modes) != len(self.knots) - 1:
            raise ValueError("one mode per knot interval")

    @classmethod
    def constant(cls, d: float) -> "Profile":
        return cls([(0.0, d), (1.0, d)], ["linear"])

    def __call__(self, s):
        s = np.asarray(s, dtype=float)
        ks = np.array([k[0] for k in self.knots])
        kd = np.array([k[1] for k in self.knots])
        out = np.full(s.shape, kd[0])
        out = np.where(s >= ks[-1], kd[-1], out)
        for i, mode in enumerate(self.modes):
            a, b = ks[i], ks[i + 1]
            m = (s >= a) & (s < b)
            if not np.any(m) or b <= a:
                continue
            t = (s[m] - a) / (b - a)
            if mode == "smooth":
                t = t * t * (3 - 2 * t)
            out[m] = kd[i] + (kd[i + 1] - kd[i]) * t
        return out

    def shifted(self, dd: float) -> "Profile":
        return Profile([(s, d + dd) for s, d in self.knots], list(self.modes))


def sample_profile(ref: ReferenceLine, profile: Profile, s0: float, s1: float, spacing: float = 1.0,
                   reverse: bool = False) -> np.ndarray:
    """World polyline of a profile between stations s0 and s1, resampled at `spacing` metres of arc."""
    n = max(2, int(np.ceil((s1 - s0) / (spacing / 4))) + 1)
    s = np.linspace(s0, s1, n)
    pts = ref.to_world(s, profile(s))
    if reverse:
        pts = pts[::-1]
    return resample(pts, spacing)
