"""Traffic: IDM vehicles that follow a layout polyline and merge out of closed lanes (also from a standstill).

Each vehicle follows one Path (``option:``, ``corridor:`` or ``lane:`` of the layout). Longitudinal control is
IDM against the nearest object ahead on its path: other traffic, the ego, and, on a closed lane, an invisible
stopped obstacle at the lane end (where the lane strip enters the closed area). Cones are never seen one by
one. A vehicle on a closed lane looks for a gap on the nearest open corridor lane of the same direction once
it is within MERGE_ZONE of the lane end; the gap test (both its own and the new follower's IDM deceleration
>= -B_SAFE and a minimum physical gap) is checked every tick, so a vehicle that had to stop at the lane end
merges as soon as a gap opens. The lateral move follows a smoothstep over LC_LENGTH metres of travel.
A vehicle leaves the world (``active = False``) when it passes the end of its path. A work vehicle (Scenarios
v4) waits parked in the work space, beside its path, until it takes its gap (:func:`pulls_out`), then pulls out
along the lane change it was given and drives on as traffic.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from wzbench.sim.road import Path

IDM_A = 1.5  # m/s^2 maximum acceleration
IDM_B = 2.0  # comfortable deceleration
IDM_S0 = 2.0  # jam distance, m
IDM_DELTA = 4.0
A_MIN = -8.0  # emergency braking limit
B_SAFE = 3.0  # gap acceptance: nobody has to brake harder than this
LOOKAHEAD = 80.0
MERGE_ZONE = 80.0
LC_MIN_LENGTH = 15.0
LANE_END_MARGIN = 1.0
WORK_VEHICLE = "work_vehicle"
# HCM 2010 Exhibit 19-10 (two-way stop control): base critical headway of a minor-street right turn onto a
# four-lane major street 6.9 s, plus the heavy-vehicle adjustment 2.0 s (four-lane); a work vehicle pulling out of
# the work space into the open lane from a standstill accepts that gap
PULL_OUT_GAP_S = 6.9 + 2.0
PULL_OUT_LOOK = 400.0  # m behind it that the driver watches for approaching vehicles


def idm_accel(v: float, v0: float, t_headway: float, gap: float = math.inf, v_lead: float = 0.0) -> float:
    v0 = max(v0, 0.1)
    free = 1.0 - (max(v, 0.0) / v0) ** IDM_DELTA
    if not math.isfinite(gap):
        return IDM_A * free
    s_star = IDM_S0 + max(0.0, v * t_headway + v * (v - v_lead) / (2.0 * math.sqrt(IDM_A * IDM_B)))
    g = max(gap, 0.1)
    return IDM_A * (free - (s_star / g) ** 2)


@dataclass
class TrafficVehicle:
    vehicle_id: int
    kind: str
    x: float
    y: float
    yaw: float
    speed: float
    length: float
    width: float
    path: Path = field(repr=False)
    s: float = 0.0
    v0: float = 10.0
    t_headway: float = 1.5
    offset0: float = 0.0  # lateral offset at the start of a lane change
    lc_s0: float = 0.0
    lc_len: float = 0.0
    target: Path | None = field(default=None, repr=False)  # open lane to merge into (closed-lane vehicles)
    active: bool = True
    merged: bool = False
    parked: bool = False  # a work vehicle waiting in the work space for its gap (kind "work_vehicle")
    gap_s: float = 0.0  # the time gap it accepts to pull out, s

    def offset(self) -> tuple[float, float]:
        """Current lateral offset from the path and its derivative along s."""
        if self.lc_len <= 0.0:
            return 0.0, 0.0
        u = (self.s - self.lc_s0) / self.lc_len
        if u >= 1.0:
            self.lc_len = 0.0
            return 0.0, 0.0
        u = max(u, 0.0)
        return self.offset0 * (1.0 - u * u * (3.0 - 2.0 * u)), -self.offset0 * 6.0 * u * (1.0 - u) / self.lc_len

    def place(self) -> None:
        off, doff = self.offset()
        x, y, h = self.path.pose(self.s, off)
        self.x, self.y, self.yaw = x, y, h + math.atan(doff)

    def as_tuple(self) -> tuple:
        base = (self.vehicle_id, self.x, self.y, self.yaw, self.speed, self.s, self.offset0, self.lc_s0,
                self.lc_len, float(self.active), float(self.merged))
        return base + (float(self.parked),) if self.kind == WORK_VEHICLE else base


def _ahead_on(path: Path, s_self: float, lat_self: float, width: float, others: list[tuple], horizon: float,
              behind: float = 5.0):
    """Nearest object ahead of s_self and nearest behind on `path`.

    others: [(key, x, y, v, yaw, length, width, path, s, offset)] (path None for the ego). Objects on the same
    path use their own arc length; the others are projected. Returns ((centre gap along the path, speed along
    the path, length, key) or None) for the leader and for the follower.
    """
    lead = follow = None
    px, py, h0 = path.pose(s_self)
    c0, s0 = math.cos(h0), math.sin(h0)
    lim = (horizon + 10.0) ** 2
    for o in others:
        if o[7] is path:
            so, lat = o[8], o[9]
            v_along = o[3] * math.cos(o[4] - path.pose(so)[2]) if o[9] != 0.0 else o[3]
        else:
            dx, dy = o[1] - px, o[2] - py
            if dx * dx + dy * dy > lim:
                continue
            ahead = dx * c0 + dy * s0
            if ahead < -behind - 10.0:
                continue
            so, lat = path.project1(o[1], o[2], s_self + ahead)
            v_along = o[3] * math.cos(o[4] - path.pose(so)[2])
        if abs(lat - lat_self) > 0.5 * (width + o[6]) + 0.3:
            continue
        ds = so - s_self
        if ds > 0.0:
            if ds <= horizon and (lead is None or ds < lead[0]):
                lead = (ds, v_along, o[5], o[0])
        elif -ds <= behind and (follow is None or -ds < follow[0]):
            follow = (-ds, v_along, o[5], o[0])
    return lead, follow


def stop_line_accel(v: TrafficVehicle, rules) -> float:
    """The IDM acceleration that keeps `v` behind the stop lines it must obey (wzbench.sim.signals.StopRule:
    STOP always, YELLOW when it can still stop at the comfortable deceleration); +inf when none applies."""
    from wzbench.sim.signals import GO, YELLOW, stopping_distance

    acc = math.inf
    c, s = math.cos(v.yaw), math.sin(v.yaw)
    for r in rules:
        if r.state == GO or c * r.hx + s * r.hy < 0.5:
            continue
        dx, dy = r.x - v.x, r.y - v.y
        along, lat = dx * r.hx + dy * r.hy, -dx * r.hy + dy * r.hx
        front = along - 0.5 * v.length
        if abs(lat) > r.half_width + 1.0 or front < -0.5 or front > LOOKAHEAD:
            continue
        if r.state == YELLOW and front < stopping_distance(v.speed) and v.speed > 0.5:
            continue  # committed: it goes on through the yellow
        acc = min(acc, idm_accel(v.speed, v.v0, v.t_headway, max(front - 0.5, 0.1), 0.0))
    return acc


def step_traffic(vehicles: list[TrafficVehicle], ego: tuple, dt: float, grip: float | None = None,
                 stops=()) -> None:
    """Advance all active vehicles one tick (decisions from the state at the start of the tick).

    ego: (key, x, y, speed, yaw, length, width). `grip`: the most a tyre transmits on this road (m/s^2,
    wzbench.sim.tyres), which bounds the IDM's braking and acceleration; None: the dry-road limits. `stops`: the
    stop lines of one-lane two-way traffic control this tick (wzbench.sim.signals.stop_rules), obeyed as a
    stopped leader at the line.
    """
    a_min, a_max = (A_MIN, IDM_A) if grip is None else (max(A_MIN, -grip), min(IDM_A, grip))
    act = [v for v in vehicles if v.active]
    if not act:
        return
    everyone = [(v.vehicle_id, v.x, v.y, v.speed, v.yaw, v.length, v.width, v.path, v.s, v.offset()[0])
                for v in act] + [tuple(ego) + (None, 0.0, 0.0)]
    plans = []
    for v in act:
        others = [o for o in everyone if o[0] != v.vehicle_id]
        if v.parked:
            v.parked = not pulls_out(v, others, ego)
            if v.parked:
                continue
        off, _ = v.offset()
        lead, _ = _ahead_on(v.path, v.s, off, v.width, others, LOOKAHEAD)
        acc = idm_accel(v.speed, v.v0, v.t_headway)
        if lead is not None:
            acc = idm_accel(v.speed, v.v0, v.t_headway, lead[0] - 0.5 * (v.length + lead[2]), lead[1])
        if stops:
            acc = min(acc, stop_line_accel(v, stops))
        switch = None
        if math.isfinite(v.path.lane_end):
            to_end = v.path.lane_end - LANE_END_MARGIN - v.s - 0.5 * v.length
            acc = min(acc, idm_accel(v.speed, v.v0, v.t_headway, to_end, 0.0))
            if v.target is not None and to_end < MERGE_ZONE:
                switch = _gap_ok(v, others)
        plans.append((v, max(a_min, min(acc, a_max)), switch))
    for v, acc, switch in plans:
        if switch is not None:
            s_t, lat_t = switch
            v.path, v.s, v.target, v.merged = v.target, s_t, None, True
            v.offset0, v.lc_s0, v.lc_len = lat_t, s_t, max(LC_MIN_LENGTH, 2.0 * v.speed)
        v_new = max(0.0, v.speed + acc * dt)
        v.s += 0.5 * (v.speed + v_new) * dt
        v.speed = v_new
        if v.s - 0.5 * v.length > v.path.length:
            v.active = False
        v.place()


def pulls_out(v: TrafficVehicle, others: list[tuple], ego: tuple) -> bool:
    """Whether a parked work vehicle pulls out now. It leaves just before the ego passes: when the ego (in any lane
    of its direction) is between its accepted gap and one second more from it, provided the nearest vehicle
    approaching in the lane it joins is at least that gap away and nothing stands in that lane within its pull-out
    length ahead. An ego that stands, or has passed, keeps it waiting."""
    key, ex, ey, ev, eyaw, elen = ego[:6]
    s_e, _lat = v.path.project1(ex, ey, v.s - math.hypot(ex - v.x, ey - v.y))
    v_e = ev * math.cos(eyaw - v.path.pose(s_e)[2])
    if v_e < 0.5 or s_e >= v.s:
        return False
    if not v.gap_s <= (v.s - s_e - 0.5 * (v.length + elen)) / v_e <= v.gap_s + 1.0:
        return False
    lead, _ = _ahead_on(v.path, v.s, 0.0, v.width, others, v.lc_len + v.length)
    if lead is not None:
        return False
    _, follow = _ahead_on(v.path, v.s, 0.0, v.width, others, PULL_OUT_LOOK, behind=PULL_OUT_LOOK)
    return follow is None or (follow[0] - 0.5 * (v.length + follow[2])) / max(follow[1], 0.1) >= v.gap_s


def _gap_ok(v: TrafficVehicle, others: list[tuple]):
    """(s, lateral) on the target lane if merging now is safe for v and for its new follower, else None."""
    tgt = v.target
    s_t, lat_t = tgt.project1(v.x, v.y, v.s)
    lead, follow = _ahead_on(tgt, s_t, 0.0, v.width, others, LOOKAHEAD, behind=LOOKAHEAD)
    if lead is not None:
        gap = lead[0] - 0.5 * (v.length + lead[2])
        if gap < 1.0 or idm_accel(v.speed, v.v0, v.t_headway, gap, lead[1]) < -B_SAFE:
            return None
    if follow is not None:
        gap = follow[0] - 0.5 * (v.length + follow[2])
        if gap < 1.0 or idm_accel(follow[1], max(follow[1], v.v0), 1.5, gap, v.speed) < -B_SAFE:
            return None
    return s_t, lat_t
