"""Drawing floor plans: on a matplotlib Axes (reports, figures) and as a top-down RGB
image in numpy/OpenCV (gymnasium ``rgb_array`` renders), with the world->pixel transform
so callers can draw the robot, trajectories or goals on top."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import cv2
import numpy as np

from sim.floorplan import FloorPlan
from sim.geometry import box_corners

ROOM_COLORS: dict[str, tuple[int, int, int]] = {
    "room": (235, 225, 200),
    "corridor": (215, 215, 215),
    "open_plan": (205, 225, 245),
    "kitchen": (250, 215, 190),
    "lab": (210, 240, 210),
    "office": (240, 220, 240),
    "cubicles": (225, 235, 195),
}
OUTSIDE = (70, 70, 75)
WALL = (25, 25, 30)
FURNITURE = (150, 120, 90)
DOOR_OPEN = (60, 170, 60)
DOOR_CLOSED = (200, 50, 40)
PLACE = {"delivery": (30, 90, 200), "charger": (230, 150, 0), "other": (120, 120, 120)}
ROUTE = (200, 30, 160)
PERSON = (40, 40, 200)


@dataclass(frozen=True)
class WorldToPixel:
    """Maps world metres to image pixels: u = (x - x0) * scale, v = (y_top - y) * scale.

    Pixel (u, v) has u to the right and v down, so the image shows the plan with +y up.
    """

    scale: float  # pixels per metre
    x0: float
    y_top: float
    width: int
    height: int

    def __call__(self, xs: Any, ys: Any) -> tuple[np.ndarray, np.ndarray]:
        return ((np.asarray(xs, float) - self.x0) * self.scale, (self.y_top - np.asarray(ys, float)) * self.scale)

    def inverse(self, us: Any, vs: Any) -> tuple[np.ndarray, np.ndarray]:
        return (np.asarray(us, float) / self.scale + self.x0, self.y_top - np.asarray(vs, float) / self.scale)

    def matrix(self) -> np.ndarray:
        """The 2x3 affine matrix [u, v]^T = M @ [x, y, 1]^T."""
        s = self.scale
        return np.array([[s, 0.0, -s * self.x0], [0.0, -s, s * self.y_top]])

    def points(self, xy: np.ndarray, shift: int = 0) -> np.ndarray:
        """(N, 2) world points to int32 pixel points for cv2 (with ``shift`` sub-pixel bits)."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        u, v = self(xy[:, 0], xy[:, 1])
        return np.round(np.column_stack([u, v]) * (1 << shift)).astype(np.int32)


def _wall_polys(plan: FloorPlan, which: str, t: float) -> list[np.ndarray]:
    boxes = [b for b in plan.wall_segments_with_gaps(which=which, t=t) if b.center[2] - b.half_size[2] <= 1e-9]
    return [box_corners(b.center[0], b.center[1], b.yaw, 2 * b.half_size[0], 2 * b.half_size[1]) for b in boxes]


def render_topdown(plan: FloorPlan, px_per_m: float = 20.0, *, t: float = 0.0, margin: float = 0.5,
                   routes: Iterable[str] = (), show_places: bool = True,
                   show_furniture: bool = True, show_people: bool = True) -> tuple[np.ndarray, WorldToPixel]:
    """A (H, W, 3) uint8 top-down picture of the plan at time ``t`` and its WorldToPixel.

    Rooms are filled by kind, walls black, furniture brown, door openings green when open
    and red when closed at ``t``, places as dots, people where they are at ``t``, the
    named ``routes`` as polylines.
    """
    xmin, ymin, xmax, ymax = plan.bounds
    x0, y_top = xmin - margin, ymax + margin
    width = int(math.ceil((xmax - xmin + 2 * margin) * px_per_m))
    height = int(math.ceil((ymax - ymin + 2 * margin) * px_per_m))
    tf = WorldToPixel(float(px_per_m), x0, y_top, width, height)
    img = np.empty((height, width, 3), np.uint8)
    img[:] = OUTSIDE
    sh = 3
    for kind in ROOM_COLORS:
        polys = [tf.points(r.vertices, sh) for r in plan.rooms if r.kind == kind]
        if polys:
            cv2.fillPoly(img, polys, ROOM_COLORS[kind], cv2.LINE_8, sh)
    if show_furniture and plan.furniture:
        cv2.fillPoly(img, [tf.points(f.corners(), sh) for f in plan.furniture], FURNITURE, cv2.LINE_8, sh)
    cv2.fillPoly(img, [tf.points(p, sh) for p in _wall_polys(plan, "all", t)], WALL, cv2.LINE_8, sh)
    for door, box in plan.door_gaps():
        color = DOOR_OPEN if door.is_open_at(t) else DOOR_CLOSED
        poly = box_corners(box.center[0], box.center[1], box.yaw, 2 * box.half_size[0], 2 * box.half_size[1])
        cv2.fillPoly(img, [tf.points(poly, sh)], color, cv2.LINE_8, sh)
    lw = max(1, int(round(px_per_m * 0.06)))
    for name in routes:
        pts = tf.points(plan.route(name).points, sh)
        cv2.polylines(img, [pts], False, ROUTE, lw, cv2.LINE_8, sh)
    if show_places:
        rad = max(2, int(round(px_per_m * 0.2)))
        for p in plan.places:
            c = tf.points(np.array([[p.x, p.y]]))[0]
            cv2.circle(img, (int(c[0]), int(c[1])), rad, PLACE[p.kind], -1, cv2.LINE_8)
    if show_people:
        for person in plan.people:
            c = tf.points(person.position_at(t)[None])[0]
            cv2.circle(img, (int(c[0]), int(c[1])), max(2, int(round(person.radius * px_per_m))), PERSON, -1,
                       cv2.LINE_8)
    return img, tf


def draw_robot(img: np.ndarray, tf: WorldToPixel, pose: Sequence[float], radius: float = 0.25,
               color: tuple[int, int, int] = (220, 30, 30)) -> np.ndarray:
    """Draw a robot disc with a heading tick at pose (x, y, theta) on ``img`` in place."""
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    c = tf.points(np.array([[x, y]]))[0]
    tip = tf.points(np.array([[x + radius * 1.6 * math.cos(th), y + radius * 1.6 * math.sin(th)]]))[0]
    r = max(2, int(round(radius * tf.scale)))
    cv2.circle(img, (int(c[0]), int(c[1])), r, color, -1, cv2.LINE_8)
    cv2.line(img, (int(c[0]), int(c[1])), (int(tip[0]), int(tip[1])), (255, 255, 255), max(1, r // 3), cv2.LINE_8)
    return img


def _label_point(room: Any) -> tuple[float, float]:
    """A point inside the room for its label (the centroid unless that falls outside)."""
    cx, cy = room.centroid
    if bool(room.contains(cx, cy)):
        return cx, cy
    v = room.vertices
    xs = np.linspace(v[:, 0].min(), v[:, 0].max(), 25)
    ys = np.linspace(v[:, 1].min(), v[:, 1].max(), 25)
    gx, gy = np.meshgrid(xs, ys)
    inside = room.contains(gx, gy)
    d = np.hypot(gx - cx, gy - cy)
    d[~inside] = np.inf
    k = int(np.argmin(d))
    return float(gx.flat[k]), float(gy.flat[k])


def plot_floorplan(plan: FloorPlan, ax: Any = None, *, t: float = 0.0, routes: Iterable[str] | bool = ("tour",),
                   show_names: bool = True, show_places: bool = True, show_furniture: bool = True,
                   route_colors: Sequence[str] = ("tab:purple", "tab:orange", "tab:cyan", "tab:olive")) -> Any:
    """Draw the plan on a matplotlib Axes (created if None) and return the Axes.

    ``routes``: route names to draw, True for all, False for none.
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    if ax is None:
        _, ax = plt.subplots(figsize=(10, 10 * (plan.bounds[3] - plan.bounds[1] + 1) / (plan.bounds[2] - plan.bounds[0] + 1)))
    rgb = lambda c: tuple(v / 255 for v in c)  # noqa: E731
    ax.add_collection(PolyCollection([r.vertices for r in plan.rooms],
                                     facecolors=[rgb(ROOM_COLORS[r.kind]) for r in plan.rooms],
                                     edgecolors="none", zorder=0))
    if show_furniture and plan.furniture:
        ax.add_collection(PolyCollection([f.corners() for f in plan.furniture], facecolors=rgb(FURNITURE),
                                         edgecolors=rgb((90, 70, 50)), linewidths=0.3, zorder=1))
    ax.add_collection(PolyCollection(_wall_polys(plan, "all", t), facecolors=rgb(WALL), edgecolors="none", zorder=2))
    gaps = plan.door_gaps()
    if gaps:
        polys = [box_corners(b.center[0], b.center[1], b.yaw, 2 * b.half_size[0], 2 * b.half_size[1]) for _, b in gaps]
        cols = [rgb(DOOR_OPEN if d.is_open_at(t) else DOOR_CLOSED) for d, _ in gaps]
        ax.add_collection(PolyCollection(polys, facecolors=cols, edgecolors="none", zorder=2))
    if routes is True:
        names = [r.name for r in plan.routes]
    elif routes is False:
        names = []
    else:
        names = [n for n in routes if n in {r.name for r in plan.routes}]
    for k, name in enumerate(names):
        p = plan.route(name).points
        color = route_colors[k % len(route_colors)]
        ax.plot(p[:, 0], p[:, 1], "-", color=color, lw=1.2, zorder=3, label=f"route {name}")
        mid = 0.5 * (p[:-1] + p[1:])
        d = p[1:] - p[:-1]
        d = 0.6 * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        ax.quiver(mid[:, 0] - d[:, 0] / 2, mid[:, 1] - d[:, 1] / 2, d[:, 0], d[:, 1], color=color, angles="xy",
                  scale_units="xy", scale=1.0, width=0.003, zorder=3)
    for person in plan.people:
        path = np.asarray(person.path + ((person.path[0],) if person.loop else ()), float)
        ax.plot(path[:, 0], path[:, 1], ":", color=rgb(PERSON), lw=1.0, zorder=3)
        px, py = person.position_at(t)
        ax.plot(px, py, "o", color=rgb(PERSON), ms=6, zorder=4)
    if show_places:
        for p in plan.places:
            ax.plot(p.x, p.y, "*" if p.kind == "charger" else "o", color=rgb(PLACE[p.kind]), ms=7, zorder=4)
            ax.annotate(p.name, (p.x, p.y), xytext=(3, 3), textcoords="offset points", fontsize=6, zorder=4)
    if show_names:
        for r in plan.rooms:
            lx, ly = _label_point(r)
            ax.text(lx, ly, r.name, ha="center", va="center", fontsize=8, weight="bold", zorder=5,
                    color="0.2")
    xmin, ymin, xmax, ymax = plan.bounds
    ax.set_xlim(xmin - 0.5, xmax + 0.5)
    ax.set_ylim(ymin - 0.5, ymax + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(plan.name)
    if names:
        ax.legend(loc="upper right", fontsize=7)
    return ax


__all__ = ["WorldToPixel", "render_topdown", "draw_robot", "plot_floorplan", "ROOM_COLORS"]
