"""LiDAR pictures a person can read (matplotlib, Agg, PNG): a bird's-eye view coloured by height above the
ground or by semantic tag, and a range image (elevation x azimuth, coloured by range) with a colour scale and
axes in degrees. Points are in the sensor frame: x forward, y right, z up (m)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wzbench.sensors import semantic  # noqa: E402

DPI = 110
GROUND_M = 0.15  # returns lower than this count as ground in the height view


def bev_picture(points: np.ndarray, tags: np.ndarray | None, path: str | Path, colour_by: str = "height",
                mount_z: float = 1.7, ahead: float = 70.0, behind: float = 15.0, side: float = 30.0) -> Path:
    """Top view, forward up and right to the right; `colour_by` "height" (m above the ground, colour bar) or
    "tag" (semantic classes, legend)."""
    pts = np.asarray(points, float)
    keep = (pts[:, 0] > -behind) & (pts[:, 0] < ahead) & (np.abs(pts[:, 1]) < side)
    pts = pts[keep]
    fig, ax = plt.subplots(figsize=(6.4, 7.2))
    ax.set_facecolor("#101214")
    if colour_by == "tag":
        if tags is None:
            raise ValueError("colour_by='tag' needs the LiDAR's semantic tags (params semantic=True)")
        t = np.asarray(tags)[keep]
        for tag in np.unique(t):
            m = t == tag
            ground = int(tag) in (semantic.ROAD, semantic.SHOULDER, semantic.OFFROAD, semantic.MARKING)
            ax.scatter(pts[m, 1], pts[m, 0], s=1.0 if ground else 4.0, c=[semantic.PALETTE[int(tag)] / 255.0],
                       linewidths=0, label=f"{semantic.NAMES.get(int(tag), tag)} ({int(m.sum())})")
        ax.legend(loc="upper right", fontsize=7, markerscale=6, framealpha=0.8)
        title = "LiDAR bird's-eye view, semantic tag"
    else:
        h = pts[:, 2] + mount_z
        low = h < GROUND_M  # ground returns in grey, everything standing on it coloured by its height
        ax.scatter(pts[low, 1], pts[low, 0], s=1.0, c="#8a9096", linewidths=0)
        sc = ax.scatter(pts[~low, 1], pts[~low, 0], s=4.0, c=h[~low], cmap="turbo", vmin=GROUND_M, vmax=3.0,
                        linewidths=0)
        fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.03, label=f"height above ground (m); grey: under {GROUND_M} m")
        title = "LiDAR bird's-eye view, height"
    ax.plot([0], [0], marker="^", color="#28dc5a", markersize=9, label="_sensor")
    ax.set_xlim(-side, side)
    ax.set_ylim(-behind, ahead)
    ax.set_aspect("equal")
    ax.set_xlabel("right of the sensor (m)")
    ax.set_ylabel("ahead of the sensor (m)")
    ax.set_title(f"{title}: {len(pts):,} points")
    ax.grid(color="#ffffff", alpha=0.12)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def range_image(points: np.ndarray, channels: int, upper_fov: float, lower_fov: float,
                columns: int = 720) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(channels, columns) range (m, NaN where no return), with the rows' elevations and columns' azimuths
    (degrees; azimuth 0 = forward, in the middle; positive to the right)."""
    pts = np.asarray(points, float)
    r = np.linalg.norm(pts[:, :3], axis=1)
    az = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
    el = np.degrees(np.arcsin(np.clip(pts[:, 2] / np.maximum(r, 1e-6), -1, 1)))
    elev = np.linspace(upper_fov, lower_fov, channels)
    row = np.clip(np.rint((upper_fov - el) / max(upper_fov - lower_fov, 1e-6) * (channels - 1)).astype(int),
                  0, channels - 1)
    step = 360.0 / columns  # the sweep's beams sit on multiples of the step from forward
    col = (np.rint(np.mod(az, 360.0) / step).astype(int) + columns // 2) % columns  # forward in the middle
    img = np.full((channels, columns), np.nan)
    order = np.argsort(-r)  # the nearest return wins a shared cell
    img[row[order], col[order]] = r[order]
    azim = (np.arange(columns) - columns // 2) * step
    return img, elev, azim


def range_picture(points: np.ndarray, path: str | Path, channels: int = 64, upper_fov: float = 10.0,
                  lower_fov: float = -30.0, max_range: float = 100.0, columns: int = 256) -> Path:
    """The range image (one column per azimuth step of the sweep) with a colour scale (m) and axes (azimuth,
    elevation in degrees); black: no return."""
    img, elev, azim = range_image(points, channels, upper_fov, lower_fov, columns)
    fig, ax = plt.subplots(figsize=(11.0, 3.4))
    cmap = plt.get_cmap("viridis_r").copy()
    cmap.set_bad("black")
    im = ax.imshow(np.ma.masked_invalid(img), aspect="auto", cmap=cmap, vmin=0.0, vmax=max_range,
                   extent=(azim[0], azim[-1], elev[-1], elev[0]), interpolation="nearest")
    fig.colorbar(im, ax=ax, fraction=0.03, pad=0.01, label="range (m)")
    ax.set_xlabel("azimuth (deg; 0 = forward, + = right)")
    ax.set_ylabel("elevation (deg)")
    ax.set_xticks(np.arange(-180, 181, 30))
    ax.set_title(f"LiDAR range image: {channels} channels, {int(np.isfinite(img).sum()):,} of {img.size:,} cells "
                 "with a return")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
