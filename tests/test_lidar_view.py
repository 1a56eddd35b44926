"""LiDAR pictures of `wzbench sensors preview`: the range image puts every beam of a sweep in its own cell."""
import numpy as np
from PIL import Image

from wzbench.sensors.lidar_view import bev_picture, range_image, range_picture


def _sweep(channels=8, columns=32, upper=10.0, lower=-30.0, r=20.0):
    el = np.radians(np.linspace(upper, lower, channels))
    az = np.radians(np.arange(columns) * 360.0 / columns)
    e, a = np.meshgrid(el, az, indexing="ij")
    rr = np.full(e.shape, r)
    rr[0, 0] = 7.0  # the top channel's forward beam hits something near
    pts = np.column_stack([(rr * np.cos(e) * np.cos(a)).ravel(), (rr * np.cos(e) * np.sin(a)).ravel(),
                           (rr * np.sin(e)).ravel(), np.ones(e.size)])
    return pts.astype(np.float32)


def test_range_image_has_one_cell_per_beam_with_forward_in_the_middle():
    img, elev, azim = range_image(_sweep(), 8, 10.0, -30.0, 32)
    assert np.isfinite(img).all() and img.shape == (8, 32)
    assert elev[0] == 10.0 and elev[-1] == -30.0 and azim[16] == 0.0
    assert abs(img[0, 16] - 7.0) < 1e-4
    assert np.allclose(np.delete(img.ravel(), 16), 20.0, atol=1e-3)


def test_pictures_are_written(tmp_path):
    pts = _sweep()
    tags = np.ones(len(pts), np.uint8)
    for p in (bev_picture(pts, tags, tmp_path / "h.png", "height"), bev_picture(pts, tags, tmp_path / "t.png", "tag"),
              range_picture(pts, tmp_path / "r.png", 8, 10.0, -30.0, 100.0, 32)):
        w, h = Image.open(p).size
        assert w >= 600 and h >= 300
