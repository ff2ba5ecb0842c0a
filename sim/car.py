"""A car driving a suburb's route: the path along the streets and a speed profile a driver keeps.

The route's streets become one centre line, kept to the left-hand lane (``lane_offset_m``
from the centre, as on St Lucia's roads), with a turnaround loop wherever it turns back (dead ends);
the car follows that line by pure pursuit (a kinematic bicycle steering for a point a few
metres ahead, no tighter than its turning circle), so corners are arcs, not kinks. The
speed at every metre is the least of the street's limit and what the curvature allows
(``max_lateral_mps2``: a driver slows for corners and roundabouts), then limited forward by
the acceleration and backward by the braking it can do. :func:`drive` samples the drive
every ``dt`` seconds as poses (x, y, heading) and speeds: ground truth for a camera on the
roof. Pure numpy; the world the camera sees is built elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.suburb import Suburb, SuburbError


@dataclass(frozen=True)
class CarConfig:
    """How the car drives."""

    max_accel_mps2: float = 1.5      # a calm driver's acceleration
    max_brake_mps2: float = 2.5
    max_lateral_mps2: float = 2.0    # cornering: v^2 * curvature stays below this
    lane_offset_m: float = 2.0       # left of the centre line (drives on the left)
    turn_radius_m: float = 6.0       # the turnaround loop where the route turns back
    step_m: float = 1.0              # the path is sampled this finely
    camera_height_m: float = 1.5     # the roof camera
    lookahead_m: float = 6.0         # pure pursuit: the driver steers for the lane this far ahead
    min_turn_radius_m: float = 5.0   # the tightest turn the car makes (wheelbase 2.7 m, 28 deg lock)

    def __post_init__(self) -> None:
        for name in ("max_accel_mps2", "max_brake_mps2", "max_lateral_mps2", "turn_radius_m", "step_m",
                     "camera_height_m", "lookahead_m", "min_turn_radius_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise SuburbError("must be a finite number > 0", field=f"car.{name}", value=v)
        if not (isinstance(self.lane_offset_m, (int, float)) and math.isfinite(self.lane_offset_m)):
            raise SuburbError("must be a finite number", field="car.lane_offset_m", value=self.lane_offset_m)


@dataclass(frozen=True)
class DrivePath:
    """The route as one centre line: points (N, 2) every ``step_m``, the speed limit at each
    (m/s) and the street each lies on."""

    points: np.ndarray
    limit_mps: np.ndarray
    street: np.ndarray           # index into suburb.streets (-1: a turnaround loop)
    leg: np.ndarray | None = None  # index of the route step (route[leg] -> route[leg + 1]) each lies on

    @property
    def length_m(self) -> float:
        return float(np.hypot(*np.diff(self.points, axis=0).T).sum())


def _street_between(s: Suburb, a: str, b: str) -> tuple[int, bool]:
    best, rev, length = -1, False, math.inf
    for k, st in enumerate(s.streets):
        if {st.a, st.b} == {a, b} and st.length_m < length:
            best, rev, length = k, st.a != a, st.length_m
    if best < 0:
        raise SuburbError("no street joins these junctions", file=s.file, field="route", value=[a, b])
    return best, rev


def _resample(p: np.ndarray, step: float) -> np.ndarray:
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(p, axis=0).T))]
    s = np.arange(0.0, d[-1], step)
    return np.column_stack([np.interp(s, d, p[:, 0]), np.interp(s, d, p[:, 1])])


def turnaround(end: np.ndarray, direction: np.ndarray, radius: float, step: float) -> np.ndarray:
    """Points of a turnaround loop beginning and ending at ``end``: left ``radius`` arc 60 deg,
    right arc 300 deg round a centre ahead, left arc 60 deg; the car leaves heading back the
    way it came, its heading turned smoothly through 180 deg (no reversal on the spot)."""
    u = np.asarray(direction, float) / max(float(np.hypot(*direction)), 1e-12)
    left = np.array([-u[1], u[0]])
    heading = math.atan2(u[1], u[0])
    c1 = end + radius * left
    c2 = end + math.sqrt(3.0) * radius * u
    c3 = end - radius * left

    def arc(centre, a0, sweep):
        n = max(2, int(math.ceil(abs(sweep) * radius / step)))
        ang = heading + a0 + np.linspace(0.0, sweep, n, endpoint=False)
        return centre + radius * np.column_stack([np.cos(ang), np.sin(ang)])

    third = math.pi / 3
    return np.vstack([arc(c1, -math.pi / 2, third),                 # from end, turning left
                      arc(c2, math.pi - math.pi / 6, -5 * third),    # round the bulb, turning right
                      arc(c3, math.pi / 6, third)])[1:]              # back onto the street


def pursue(line: np.ndarray, lookahead: float, min_radius: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """The path of a kinematic bicycle steering by pure pursuit along ``line``: every ``step``
    metres it turns towards the line's point ``lookahead`` ahead, no tighter than
    ``min_radius``. Returns its points and, for each, the index of the line's nearest point."""
    line = np.asarray(line, float)
    n = len(line)
    if n < 3:
        return line.copy(), np.arange(n)
    x, y = line[0]
    d = line[min(2, n - 1)] - line[0]
    th = math.atan2(d[1], d[0])
    k_max = 1.0 / min_radius
    idx, out, near = 0, [(x, y)], [0]
    window = int(max(8, 4 * lookahead / step))
    max_steps = int(4 * n + 100)
    for _ in range(max_steps):
        # progress: the nearest line point a little ahead of the last one
        ahead = line[idx: idx + window]
        idx += int(np.argmin((ahead[:, 0] - x) ** 2 + (ahead[:, 1] - y) ** 2))
        if idx >= n - 1 or (idx >= n - 3 and math.hypot(line[-1, 0] - x, line[-1, 1] - y) < step):
            break
        part = line[idx: idx + window]
        dist = np.hypot(part[:, 0] - x, part[:, 1] - y)
        far = np.flatnonzero(dist >= lookahead)
        j = idx + (int(far[0]) if far.size else len(part) - 1)
        alpha = math.atan2(line[j, 1] - y, line[j, 0] - x) - th
        alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
        kappa = max(-k_max, min(k_max, 2.0 * math.sin(alpha) / max(dist[j - idx], 1e-6)))
        th += kappa * step
        x += step * math.cos(th - 0.5 * kappa * step)
        y += step * math.sin(th - 0.5 * kappa * step)
        out.append((x, y))
        near.append(idx)
    out.append(tuple(line[-1]))
    near.append(n - 1)
    return np.asarray(out), np.asarray(near, dtype=np.int64)


def drive_path(s: Suburb, route: tuple[str, ...], config: CarConfig | None = None) -> DrivePath:
    """The centre line of driving ``route`` (junction ids joined by streets), in its lane."""
    c = config or CarConfig()
    if len(route) < 2:
        raise SuburbError("a route needs at least two junctions", file=s.file, field="route", value=list(route))
    kinds = {j.id: j.kind for j in s.junctions}
    pieces, limits, owners, legs = [], [], [], []
    for i, (a, b) in enumerate(zip(route, route[1:])):
        k, rev = _street_between(s, a, b)
        st = s.streets[k]
        line = np.asarray(st.points, float)[::-1] if rev else np.asarray(st.points, float)
        p = np.vstack([_resample(line, c.step_m), line[-1:]])
        pieces.append(p[:-1])
        limits.append(np.full(len(p) - 1, st.speed_kmh / 3.6))
        owners.append(np.full(len(p) - 1, k))
        legs.append(np.full(len(p) - 1, i))
        if i + 2 < len(route) and (kinds.get(b) == "dead_end" or route[i + 2] == a):
            # the route turns back here: a turnaround loop (the light-bulb shape of a cul-de-sac)
            loop = turnaround(p[-1], p[-1] - p[-2], c.turn_radius_m, c.step_m)
            pieces.append(loop)
            limits.append(np.full(len(loop), 25.0 / 3.6))
            owners.append(np.full(len(loop), -1))
            legs.append(np.full(len(loop), i))
    last = s.junction(route[-1])
    pts = np.vstack(pieces + [np.array([[last.x, last.y]])])
    limit = np.r_[np.concatenate(limits), limits[-1][-1]]
    street = np.r_[np.concatenate(owners), owners[-1][-1]]
    leg = np.r_[np.concatenate(legs), legs[-1][-1]]
    keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-6]
    pts, limit, street, leg = pts[keep], limit[keep], street[keep], leg[keep]
    if c.lane_offset_m:
        t = np.gradient(pts, axis=0)
        t /= np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-9)[:, None]
        pts = pts + c.lane_offset_m * np.column_stack([-t[:, 1], t[:, 0]])
    # the car steers along that line (corners and the offset's folds are cut along arcs)
    pts, nearest = pursue(pts, c.lookahead_m, c.min_turn_radius_m, c.step_m)
    return DrivePath(points=pts, limit_mps=limit[nearest], street=street[nearest].astype(np.int64),
                     leg=leg[nearest].astype(np.int64))


def curvature(points: np.ndarray) -> np.ndarray:
    """Unsigned curvature (1/m) at every point of a polyline (circle through neighbours)."""
    p = np.asarray(points, float)
    a, b, c = p[:-2], p[1:-1], p[2:]
    ab, bc, ca = (np.hypot(*(b - a).T), np.hypot(*(c - b).T), np.hypot(*(a - c).T))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    k = 2.0 * cross / np.maximum(ab * bc * ca, 1e-12)
    return np.r_[k[:1] if len(k) else 0.0, k, k[-1:] if len(k) else 0.0][: len(p)]


def speed_profile(path: DrivePath, config: CarConfig | None = None) -> np.ndarray:
    """Speed (m/s) at each point: the street's limit, the corner's (lateral acceleration, with
    curvature smoothed over 5 m), then forward the car's acceleration and backward its
    braking; it starts and ends at rest."""
    c = config or CarConfig()
    p = path.points
    ds = np.hypot(*np.diff(p, axis=0).T)
    k = curvature(p)
    w = max(1, int(round(5.0 / c.step_m)))
    k = np.convolve(k, np.ones(2 * w + 1) / (2 * w + 1), mode="same")
    v = np.minimum(path.limit_mps, np.sqrt(c.max_lateral_mps2 / np.maximum(k, 1e-9)))
    v[0] = v[-1] = 0.0
    for i in range(1, len(v)):                      # accelerate no faster than the car can
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * c.max_accel_mps2 * ds[i - 1]))
    for i in range(len(v) - 2, -1, -1):             # brake in time for what comes
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * c.max_brake_mps2 * ds[i]))
    return v


def _timing(path: DrivePath, config: CarConfig | None, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Speeds at the path points, arc length at each, the frame times and the arc length at each frame."""
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise SuburbError("must be a finite number > 0", field="dt", value=dt)
    v = speed_profile(path, config)
    ds = np.hypot(*np.diff(path.points, axis=0).T)
    s = np.r_[0.0, np.cumsum(ds)]
    # time to each point: ds over the mean speed of the segment (a floor keeps a start at rest finite)
    seg_v = np.maximum(0.5 * (v[1:] + v[:-1]), 0.05)
    t_at = np.r_[0.0, np.cumsum(ds / seg_v)]
    t = np.arange(0.0, t_at[-1], dt)
    return v, s, t_at, t


def frame_points(path: DrivePath, config: CarConfig | None = None, dt: float = 0.1) -> np.ndarray:
    """For each frame of :func:`drive`, the index of the path point the car has just passed
    (so ``path.street[i]`` and ``path.leg[i]`` say where each frame was taken)."""
    _, s, t_at, t = _timing(path, config, dt)
    along = np.interp(t, t_at, s)
    return np.clip(np.searchsorted(s, along, side="right") - 1, 0, len(s) - 1)


def drive(path: DrivePath, config: CarConfig | None = None, dt: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The drive sampled every ``dt`` s: times (T,), poses (T, 3: x, y, heading) and speeds (T,)."""
    v, s, t_at, t = _timing(path, config, dt)
    p = path.points
    along = np.interp(t, t_at, s)
    x, y = np.interp(along, s, p[:, 0]), np.interp(along, s, p[:, 1])
    heading_pts = np.unwrap(np.arctan2(np.gradient(p[:, 1]), np.gradient(p[:, 0])))
    th = np.interp(along, s, heading_pts)
    speed = np.interp(t, t_at, v)
    return t, np.column_stack([x, y, (th + math.pi) % (2 * math.pi) - math.pi]), speed
