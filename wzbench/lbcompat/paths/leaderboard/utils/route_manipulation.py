"""Route helpers agents import from leaderboard.utils.route_manipulation (wzbench stand-in)."""
from __future__ import annotations

import math

LANE_CHANGES = ("CHANGELANELEFT", "CHANGELANERIGHT")


def _option_name(option) -> str:
    return getattr(option, "name", str(option))


def downsample_route(route, sample_factor):
    """Indices of the route points to keep: every command change (for a lane change the point before it as
    well), a point once `sample_factor` metres have passed since the last kept one, and the last point."""
    keep: list[int] = []
    last = None
    dist = 0.0
    for i, (transform, option) in enumerate(route):
        loc = transform.location
        if i == 0:
            keep.append(0)
        else:
            prev_option = route[i - 1][1]
            dist += math.dist((loc.x, loc.y), (last.x, last.y))
            if _option_name(option) != _option_name(prev_option):
                if _option_name(option) in LANE_CHANGES and i - 1 not in keep:
                    keep.append(i - 1)
                keep.append(i)
                dist = 0.0
            elif dist >= sample_factor:
                keep.append(i)
                dist = 0.0
        last = loc
    if route and keep[-1] != len(route) - 1:
        keep.append(len(route) - 1)
    return keep


def location_route_to_gps(route, lat_ref=0.0, lon_ref=0.0):
    """[(carla.Transform, option)] -> [({"lat", "lon", "z"}, option)] with CARLA's geo-reference (0, 0)."""
    from wzbench.api.frames import xy_to_gnss

    out = []
    for transform, option in route:
        lat, lon, _ = xy_to_gnss([[transform.location.x, transform.location.y]])[0]
        out.append(({"lat": float(lat), "lon": float(lon), "z": float(transform.location.z)}, option))
    return out
