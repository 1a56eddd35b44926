"""Traffic-control perception of the rules stack: a flagger's STOP paddle or a temporary signal's red or yellow
lens ahead, and the stop it asks for.

A modular stack's traffic-light module fuses its LiDAR and camera: the LiDAR says where a tall roadside object
stands, the camera reads its colours. Here the LiDAR's device elements (agents.rules.detect) that stand at least
CANDIDATE_H high on the right of the car, 2-60 m ahead, are candidates; each is projected into the front camera
(boxes around its footprint at a paddle's and at a signal head's height) and its pixels are counted by hue. Red is a
STOP paddle or a red lens, amber a yellow lens; anything else (an orange SLOW paddle, a green lens, a worker's
vest, a sign) asks for nothing. Colours are tested on the 8-bit image as a camera delivers it, so night and fog
(dark, grey pixels) make a control harder to read, as they do on a real road.

The stop: the car's front stops STOP_GAP before the control's station (where MUTCD places the stop line beside
the flagger or the signal trailer), further back when the head would otherwise leave the camera's view, so the
camera keeps watching it while the car waits. On red it slows for that point at COMFORT_DECEL (the governor and
the actuation brake harder when late); a yellow it cannot stop for at COMFORT_DECEL it drives through (ITE's
yellow rule); once at or past the point with some speed it goes on. How a sighting is tracked: StopPerception.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from wzbench.api.frames import ego_to_world, world_to_ego
from wzbench.api.sensors import CAMERA, SensorSpec
from wzbench.api.vehicle import LENGTH

CAMERA_ID = "rgb_controls"
CAMERA_W, CAMERA_H, CAMERA_FOV = 768, 384, 90.0
MOUNT = (1.6, 0.0, 1.7)
CANDIDATE_H = 1.5  # m: flaggers (2.1 m with the paddle) and signal masts stand taller than cones and drums
AHEAD = (2.0, 60.0)  # m, vehicle frame x
RIGHT = (0.8, 12.0)  # m, vehicle frame y (right of the car: where the route's own control stands)
PADDLE_Z = (1.45, 2.25)  # m above the road: a flagger's paddle face (1.59-2.05 m; above the camera from 1.7 m)
HEAD_Z = (3.45, 4.8)  # m: a temporary signal's head (lenses 3.47-4.45 m; an arrow board's lamps end below 3.1 m)
BOX_PAD = (0.6, 0.9)  # m added along x and y around the element's points
MIN_PIXELS = 3
LENS_ASPECT = 2.5  # an amber spot at most this much wider than tall (or taller than wide), +2 px, is a lens
RED_HUE, RED_SAT, RED_VALUE = (340.0, 12.0), 0.22, 60.0  # degrees, saturation, 8-bit value
AMBER_HUE, AMBER_SAT, AMBER_VALUE = (46.0, 66.0), 0.30, 130.0
STOP_GAP = 2.0  # m between the front bumper and the control's station when stopped
VIEW_HALF_DEG = 38.0  # keep the control this far inside the 45-degree half field of view while waiting
COMFORT_DECEL = 3.0  # m/s^2, ITE
HOLD_S = 1.5  # s a sighting outlives its last reading when the camera cannot read it (occluded, out of view)
CLEAR_FRAMES = 5  # readings of the sighting's candidate without red or amber before it is dropped (far lenses blink)
FRONT = LENGTH / 2.0


def camera_spec() -> SensorSpec:
    """The front camera the stack reads controls with: level, 90 degrees, 768 x 384."""
    return SensorSpec(CAMERA, CAMERA_ID, x=MOUNT[0], y=MOUNT[1], z=MOUNT[2], pitch=0.0, width=CAMERA_W,
                      height=CAMERA_H, fov=CAMERA_FOV)


FOCAL_PX = CAMERA_W / (2.0 * math.tan(math.radians(CAMERA_FOV) / 2.0))
HORIZON_ROW = CAMERA_H / 2.0  # the level camera's principal point


def project(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 3) vehicle-frame points (x forward, y right, z up) -> column, row (pixels) and depth (m) in the camera."""
    depth = pts[:, 0] - MOUNT[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = CAMERA_W / 2.0 + FOCAL_PX * (pts[:, 1] - MOUNT[1]) / depth
        v = HORIZON_ROW - FOCAL_PX * (pts[:, 2] - MOUNT[2]) / depth
    return u, v, depth


def hsv(bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue (degrees), saturation (0-1) and value (0-255) of an (h, w, >=3) BGR(A) uint8 patch."""
    b, g, r = (bgr[..., k].astype(np.float32) for k in range(3))
    mx, mn = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)
    c = np.maximum(mx - mn, 1e-3)
    hue = np.where(mx == r, (g - b) / c, np.where(mx == g, 2.0 + (b - r) / c, 4.0 + (r - g) / c)) * 60.0
    return np.mod(hue, 360.0), (mx - mn) / np.maximum(mx, 1.0), mx


def hues(bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of red (STOP paddle, red lens) and amber (yellow lens) pixels of a BGR(A) uint8 patch. Fog's airlight
    greys them (saturation 0.26 at 30 m in foggy_dusk), an orange SLOW paddle sits at 27-38 degrees, a lit
    yellow lens at 47-60, a work vehicle's amber light bar at 41-45 (brighter at night)."""
    hue, sat, val = hsv(bgr)
    red = ((hue >= RED_HUE[0]) | (hue <= RED_HUE[1])) & (sat >= RED_SAT) & (val >= RED_VALUE)
    amber = (hue >= AMBER_HUE[0]) & (hue <= AMBER_HUE[1]) & (sat >= AMBER_SAT) & (val >= AMBER_VALUE)
    return red, amber


def window(bgra: np.ndarray, pts: np.ndarray, z: tuple[float, float]) -> tuple[int, int, int, int] | None:
    """Rows r0:r1 and columns c0:c1 of the image over a box around an element's (k, 2) vehicle-frame footprint
    points, z m above the road, above the horizon only: on a level road everything below the camera's height (a
    red car, its tail lamps, however far behind the element) images below the horizon, a paddle's face mostly
    above it."""
    x0, y0 = pts.min(axis=0) - BOX_PAD
    x1, y1 = pts.max(axis=0) + BOX_PAD
    corners = np.array([(x, y, zz) for x in (x0, x1) for y in (y0, y1) for zz in z], dtype=float)
    u, v, depth = project(corners)
    if np.any(depth <= 0.5):
        return None
    h, w = bgra.shape[:2]
    c0, c1 = int(max(0, math.floor(u.min()))), int(min(w, math.ceil(u.max()) + 1))
    r0, r1 = int(max(0, math.floor(v.min()))), int(min(h, math.ceil(v.max()) + 1, math.floor(HORIZON_ROW)))
    return (r0, r1, c0, c1) if c1 > c0 and r1 > r0 else None


def read_state(bgra: np.ndarray, pts: np.ndarray) -> str | None:
    """'stop', 'yellow' or None for an element's (k, 2) vehicle-frame footprint points: red in the paddle's
    window, red or amber in the signal head's (amber only there: hard hats and trailers are yellow too)."""
    box = window(bgra, pts, PADDLE_Z)
    if box is not None and int(hues(bgra[box[0]:box[1], box[2]:box[3]])[0].sum()) >= MIN_PIXELS:
        return "stop"
    box = window(bgra, pts, HEAD_Z)
    if box is None:
        return None
    r0, r1, c0, c1 = box
    red, amber = hues(bgra[r0:r1, c0:c1])
    if int(red.sum()) >= MIN_PIXELS:
        return "stop"
    if int(amber.sum()) < MIN_PIXELS or not lens_shaped(amber):
        return None
    return "yellow" if alone(bgra, amber, r0, c0) else None


def lens_shaped(mask: np.ndarray) -> bool:
    """Whether a mask's pixels form one roughly round spot (a 12 in lens), not a bar (a work vehicle's 1.6 x 0.1 m
    amber light bar, lit in the same hue at close range) nor a pattern of lamps (an arrow board's)."""
    if ndimage.label(mask, structure=np.ones((3, 3)))[1] > 1:
        return False
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    h, w = rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1
    return w <= LENS_ASPECT * h + 2 and h <= LENS_ASPECT * w + 2


def alone(bgra: np.ndarray, spot: np.ndarray, r0: int, c0: int) -> bool:
    """Whether an amber spot (a mask of the patch at r0, c0) is, in the whole image within twice its size, the only
    amber and whole: a yellow lens sits between two dark lenses; an arrow board's lamps stand in a pattern 0.3-0.4
    m apart, mostly below a signal head's height; a light bar the window cut reaches on beyond it."""
    rows, cols = np.flatnonzero(spot.any(axis=1)) + r0, np.flatnonzero(spot.any(axis=0)) + c0
    reach = 2 * max(rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1, 2)
    a0, a1 = max(0, rows[0] - reach), min(bgra.shape[0], rows[-1] + reach + 1)
    b0, b1 = max(0, cols[0] - reach), min(bgra.shape[1], cols[-1] + reach + 1)
    around = hues(bgra[a0:a1, b0:b1])[1]
    if ndimage.label(around, structure=np.ones((3, 3)))[1] != 1:
        return False
    inside = np.zeros_like(around)
    inside[1:-1, 1:-1] = True
    return not (around & ~inside).any() and lens_shaped(around)


def in_view(x: float, y: float) -> bool:
    """Whether a roadside point (vehicle frame) lies inside the camera's field of view with some margin."""
    return x - MOUNT[0] > 0.5 and math.degrees(math.atan2(abs(y), x - MOUNT[0])) <= VIEW_HALF_DEG


@dataclass
class Sighting:
    """The control the car is stopping for: its footprint points (k, 2) in the world frame, its last state read
    and when."""

    pts: np.ndarray
    state: str
    time: float

    def ego(self, pose) -> np.ndarray:
        return world_to_ego(self.pts, *pose)


class StopPerception:
    """Per decision: the desired speed (m/s) a STOP paddle or a red / yellow lens ahead asks for, else None.

    A sighting is a track: found on a LiDAR candidate, then read again each decision by the camera at its own
    stored footprint (a thin mast is missed by the LiDAR's azimuth grid from some standpoints, every sweep when
    the car stands still). It ends after CLEAR_FRAMES readings in view without red or amber, HOLD_S out of view,
    or once the car is past it."""

    def __init__(self):
        self.sighting: Sighting | None = None
        self.clear = 0  # readings in a row, in view, without red or amber
        self.debug: dict = {}

    @staticmethod
    def candidates(elements) -> list:
        """The tall elements on the right ahead (footprint `pts` (k, 2) in the vehicle frame, `height`), nearest
        first."""
        out = []
        for e in elements:
            c = e.pts.mean(axis=0)
            if e.height >= CANDIDATE_H and AHEAD[0] <= c[0] <= AHEAD[1] and RIGHT[0] <= c[1] <= RIGHT[1]:
                out.append(e)
        return sorted(out, key=lambda e: float(e.pts[:, 0].min()))

    @staticmethod
    def stop_distance(x_near: float, y: float) -> float:
        """Distance from the car's reference point to where it stops for a control whose near face is at x_near."""
        gap = max(STOP_GAP, abs(y) / math.tan(math.radians(VIEW_HALF_DEG)) + MOUNT[0] - FRONT)
        return x_near - FRONT - gap

    def track(self, bgra: np.ndarray | None, elements, pose, time: float) -> None:
        """Update the sighting from this decision's image and LiDAR elements."""
        if bgra is None:
            return
        for e in self.candidates(elements):
            state = read_state(bgra, e.pts)
            if state is not None:
                self.sighting = Sighting(ego_to_world(e.pts, *pose), state, time)
                self.clear = 0
                return
        if self.sighting is None:
            return
        pts = self.sighting.ego(pose)
        near = (float(pts[:, 0].min()), float(np.median(pts[:, 1])))
        if near[0] < 0.0:
            self.sighting = None  # passed
            return
        if in_view(*near):
            state = read_state(bgra, pts)
            if state is not None:
                self.sighting.state, self.sighting.time, self.clear = state, time, 0
                return
            self.clear += 1
        if self.clear >= CLEAR_FRAMES or time - self.sighting.time > HOLD_S:
            self.sighting = None

    def update(self, bgra: np.ndarray | None, elements, pose: tuple[float, float, float], speed: float,
               time: float) -> float | None:
        self.track(bgra, elements, pose, time)
        self.debug = {"control": None if self.sighting is None else self.sighting.state}
        if self.sighting is None:
            return None
        pts = self.sighting.ego(pose)
        d = self.stop_distance(float(pts[:, 0].min()), float(np.median(pts[:, 1])))
        if self.sighting.state == "yellow" and speed * speed > 2.0 * COMFORT_DECEL * max(d, 0.0) + 1.0:
            return None  # cannot stop comfortably for the yellow: go through
        if d < -1.0 or (d < 0.0 and speed * speed > 4.0):
            return None  # at or past where it would stop
        return 0.0 if d < 0.5 else math.sqrt(2.0 * COMFORT_DECEL * d)
