"""Floor plans as data: the schema, the JSON loader, validation and geometric queries.

A floor plan is plain data (frozen dataclasses) read from ``assets/floors/<name>.json``
(format documented in ``assets/floors/FORMAT.md``). Units are metres, x right, y up,
angles in radians counter-clockwise from +x. The world builder, the sensors and the
scorers all read the same plan, so the rooms the robot is scored on are exactly the
polygons drawn here.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

import assets
from ratslam.atomic import write_text_atomic
from sim.errors import FloorPlanError
from sim.geometry import box_corners, points_in_polygon
from sim.occupancy import check_drivable

FORMAT = "ratsim-floorplan/1"

ROOM_KINDS = ("room", "corridor", "open_plan", "kitchen", "lab", "office", "cubicles")
PLACE_KINDS = ("delivery", "charger", "other")
DECORATION_KINDS = ("poster", "picture", "whiteboard", "panel", "sign", "clock")
TEXTURE_PATTERNS = ("plain", "noise", "stripes", "checker", "bricks", "tiles", "wood", "carpet", "concrete")

# Default footprint and height (sx, sy, sz) in metres of each furniture type; a file may
# give its own ``size``. An unknown type is an error.
FURNITURE_TYPES: Mapping[str, tuple[float, float, float]] = {
    "desk": (1.6, 0.8, 0.75),
    "cubicle_partition": (1.6, 0.06, 1.5),
    "shelf": (1.0, 0.4, 1.8),
    "table": (1.8, 0.9, 0.75),
    "chair": (0.5, 0.5, 0.9),
    "sofa": (2.0, 0.85, 0.8),
    "bookcase": (0.9, 0.35, 2.0),
    "cabinet": (0.8, 0.5, 1.1),
    "plant": (0.45, 0.45, 1.3),
    "counter": (2.4, 0.65, 0.92),
    "fridge": (0.7, 0.7, 1.8),
    "lab_bench": (2.4, 0.9, 0.9),
    "printer": (0.7, 0.6, 1.0),
    "trolley": (0.9, 0.5, 0.95),
    "whiteboard_stand": (1.5, 0.5, 1.9),
    "bin": (0.35, 0.35, 0.6),
}


# ----------------------------------------------------------------------------- schema


@dataclass(frozen=True)
class ValidationConfig:
    """What a valid plan needs: the robot that must drive it and how fine the check is."""

    robot_radius: float = 0.25  # Pioneer-3DX-like base, metres
    waypoint_clearance: float = 0.45  # route waypoints at least this far from walls/furniture
    place_clearance: float = 0.30  # places (delivery spots, charger) at least this far
    min_door_width: float = 0.9
    movable_margin: float = 0.15  # movable furniture keeps robot_radius + this from routes (it may be displaced)
    resolution: float = 0.05  # occupancy grid cell, metres
    check_reachability: bool = True
    max_extent_m: float = 200.0  # walls span at most this many metres each way (the occupancy grid must fit in memory)


@dataclass(frozen=True)
class Material:
    """A named surface look; ``sim.textures`` turns it into an image from ``seed``."""

    name: str
    pattern: str = "plain"
    color: tuple[int, int, int] = (200, 200, 200)
    color2: tuple[int, int, int] = (160, 160, 160)
    scale: float = 1.0  # metres covered by one texture repeat
    seed: int = 0


@dataclass(frozen=True)
class Room:
    """A named region (room or corridor) that ground-truth room labels come from."""

    name: str
    kind: str
    polygon: tuple[tuple[float, float], ...]
    floor_material: str | None = None

    @cached_property
    def vertices(self) -> np.ndarray:
        return np.asarray(self.polygon, dtype=float)

    @cached_property
    def area(self) -> float:
        x, y = self.vertices.T
        return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    @cached_property
    def centroid(self) -> tuple[float, float]:
        x, y = self.vertices.T
        cross = x * np.roll(y, -1) - np.roll(x, -1) * y
        a = cross.sum() / 2.0
        if abs(a) < 1e-12:
            return float(x.mean()), float(y.mean())
        cx = ((x + np.roll(x, -1)) * cross).sum() / (6 * a)
        cy = ((y + np.roll(y, -1)) * cross).sum() / (6 * a)
        return float(cx), float(cy)

    @cached_property
    def is_rectangle(self) -> bool:
        """True for an axis-aligned rectangle (the common case, tested by bounds alone)."""
        v = self.vertices
        if len(v) != 4:
            return False
        xs, ys = np.unique(v[:, 0]), np.unique(v[:, 1])
        return len(xs) == 2 and len(ys) == 2 and all(
            abs(v[i, 0] - v[(i + 1) % 4, 0]) < 1e-12 or abs(v[i, 1] - v[(i + 1) % 4, 1]) < 1e-12 for i in range(4))

    def contains(self, xs: Any, ys: Any) -> np.ndarray:
        """Boolean mask: which points lie inside (or on the edge of) the polygon."""
        xs, ys = np.broadcast_arrays(np.asarray(xs, float), np.asarray(ys, float))
        v = self.vertices
        eps = 1e-9
        box = ((xs >= v[:, 0].min() - eps) & (xs <= v[:, 0].max() + eps)
               & (ys >= v[:, 1].min() - eps) & (ys <= v[:, 1].max() + eps))
        if self.is_rectangle or not box.any():
            return box
        out = np.zeros(xs.shape, bool)
        out[box] = points_in_polygon(xs[box], ys[box], v)
        return out


@dataclass(frozen=True)
class Decoration:
    """A flat picture on one face of a wall: poster, whiteboard, coloured panel...

    ``position`` is the distance of its centre from the wall's start along the wall,
    ``side`` the face ("left" or "right" of the direction start->end), ``z`` its centre
    height. Its texture is ``material`` if given, else generated from ``kind`` and ``seed``.
    """

    kind: str
    position: float
    side: str
    width: float
    height: float
    z: float
    seed: int = 0
    material: str | None = None

    @property
    def texture_key(self) -> str:
        return self.material if self.material is not None else f"{self.kind}_{self.seed}"


@dataclass(frozen=True)
class Wall:
    """A straight wall: a box of ``thickness`` centred on the segment start->end."""

    id: str
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    height: float
    material: str
    decorations: tuple[Decoration, ...] = ()

    @property
    def length(self) -> float:
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    @property
    def yaw(self) -> float:
        return math.atan2(self.end[1] - self.start[1], self.end[0] - self.start[0])

    @property
    def direction(self) -> tuple[float, float]:
        n = self.length
        return ((self.end[0] - self.start[0]) / n, (self.end[1] - self.start[1]) / n)

    @property
    def left_normal(self) -> tuple[float, float]:
        dx, dy = self.direction
        return (-dy, dx)

    def point_at(self, s: float) -> tuple[float, float]:
        """The point on the centre line at distance ``s`` from the start."""
        dx, dy = self.direction
        return (self.start[0] + s * dx, self.start[1] + s * dy)


@dataclass(frozen=True)
class Door:
    """An opening in a wall, ``width`` wide, centred ``position`` metres along it.

    ``open`` is its state at t = 0; each time in ``schedule`` (seconds, increasing)
    toggles it. ``center`` and ``yaw`` are resolved from the wall when loading.
    """

    id: str
    wall: str
    position: float
    width: float
    height: float
    open: bool
    schedule: tuple[float, ...]
    center: tuple[float, float]
    yaw: float

    def is_open_at(self, t: Any) -> Any:
        """State at time(s) ``t``; vectorised over arrays of times."""
        toggles = np.searchsorted(np.asarray(self.schedule, float), np.asarray(t, float), side="right")
        state = np.logical_xor(bool(self.open), toggles % 2 == 1)
        return bool(state) if np.ndim(state) == 0 else state

    @property
    def ever_open(self) -> bool:
        return self.open or len(self.schedule) > 0


@dataclass(frozen=True)
class Furniture:
    """A box-shaped piece of furniture: centre (x, y), yaw ``theta``, ``size`` (sx, sy, sz)."""

    id: str
    type: str
    x: float
    y: float
    theta: float
    size: tuple[float, float, float]
    material: str | None = None
    movable: bool = False

    @property
    def height(self) -> float:
        return self.size[2]

    def corners(self) -> np.ndarray:
        """The footprint's four corners (4, 2), counter-clockwise."""
        return box_corners(self.x, self.y, self.theta, self.size[0], self.size[1])


@dataclass(frozen=True)
class Light:
    """A ceiling light at (x, y, z); ``intensity`` is its diffuse strength (0..1)."""

    id: str
    x: float
    y: float
    z: float
    intensity: float = 0.6


@dataclass(frozen=True)
class Place:
    """A named pose: a delivery spot, the charger or any other landmark."""

    name: str
    x: float
    y: float
    theta: float
    kind: str = "other"


@dataclass(frozen=True)
class Route:
    """A named path of waypoints (x, y); ``loop`` closes it back to the first one.

    ``revisit_from`` is the index of the first waypoint of the second pass for routes
    that explore then revisit (the RatChat protocol: first pass = learning phase,
    second pass = recognition phase); None when the route has no such split.
    """

    name: str
    waypoints: tuple[tuple[float, float], ...]
    loop: bool = False
    revisit_from: int | None = None
    description: str = ""

    @cached_property
    def points(self) -> np.ndarray:
        """Waypoints as an (N, 2) array, the first repeated at the end for a loop."""
        p = np.asarray(self.waypoints, float)
        return np.vstack([p, p[:1]]) if self.loop else p

    @property
    def segments(self) -> np.ndarray:
        """(M, 2, 2) consecutive waypoint pairs (closing segment included for loops)."""
        p = self.points
        return np.stack([p[:-1], p[1:]], axis=1)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


@dataclass(frozen=True)
class ObjectPlacement:
    """An object (by name, e.g. a mesh in assets) standing on a piece of furniture.

    ``offset`` (dx, dy) is in the furniture's frame from its centre; the object stands
    on the furniture's top surface; ``yaw`` is relative to the furniture.
    """

    name: str
    furniture: str
    offset: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0


@dataclass(frozen=True)
class Person:
    """A person walking ``path`` at ``speed`` m/s as a moving cylinder obstacle."""

    id: str
    path: tuple[tuple[float, float], ...]
    speed: float = 1.0
    loop: bool = True
    radius: float = 0.25
    height: float = 1.7
    start_time: float = 0.0

    def position_at(self, t: Any) -> np.ndarray:
        """(x, y) at time(s) ``t``: (2,) for a scalar, (N, 2) for an array.

        Looping paths close back to the first point; open paths walk back and forth.
        Before ``start_time`` the person stands at the first point.
        """
        p = np.asarray(self.path, float)
        if self.loop:
            p = np.vstack([p, p[:1]])
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = cum[-1]
        t_arr = np.asarray(t, float)
        d = np.clip(t_arr - self.start_time, 0.0, None) * self.speed
        if total <= 0:
            out = np.broadcast_to(p[0], t_arr.shape + (2,)).copy()
            return out
        if self.loop:
            d = np.mod(d, total)
        else:
            d = np.mod(d, 2 * total)
            d = np.where(d > total, 2 * total - d, d)
        x = np.interp(d, cum, p[:, 0])
        y = np.interp(d, cum, p[:, 1])
        return np.stack([x, y], axis=-1)


@dataclass(frozen=True)
class WallBox:
    """A solid piece of wall as a box: centre (x, y, z), half sizes, yaw, owner and look."""

    wall: str
    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    yaw: float
    material: str


@dataclass(frozen=True)
class DecorationPlacement:
    """A decoration in world coordinates: centre, the yaw its face points to, size, texture."""

    wall: str
    kind: str
    center: tuple[float, float, float]
    facing: float
    width: float
    height: float
    texture_key: str


@dataclass(frozen=True)
class FloorPlan:
    """One office floor: geometry, furniture, landmarks, routes and moving things."""

    name: str
    source: str
    rooms: tuple[Room, ...]
    walls: tuple[Wall, ...]
    doors: tuple[Door, ...]
    furniture: tuple[Furniture, ...]
    lights: tuple[Light, ...]
    places: tuple[Place, ...]
    routes: tuple[Route, ...]
    objects: tuple[ObjectPlacement, ...]
    people: tuple[Person, ...]
    seed: int
    materials: tuple[Material, ...] = ()
    floor_material: str | None = None
    ceiling_material: str | None = None
    ceiling_height: float = 2.7
    file: str | None = None  # where it was loaded from, for error messages

    # -- lookups ---------------------------------------------------------------------

    @cached_property
    def _by_name(self) -> dict[str, dict[str, Any]]:
        return {
            "room": {r.name: r for r in self.rooms},
            "wall": {w.id: w for w in self.walls},
            "door": {d.id: d for d in self.doors},
            "furniture": {f.id: f for f in self.furniture},
            "place": {p.name: p for p in self.places},
            "route": {r.name: r for r in self.routes},
            "material": {m.name: m for m in self.materials},
            "person": {p.id: p for p in self.people},
        }

    def _get(self, what: str, name: str) -> Any:
        try:
            return self._by_name[what][name]
        except KeyError:
            known = ", ".join(sorted(self._by_name[what])) or "none"
            raise FloorPlanError(f"no {what} of that name (known: {known})", file=self.file,
                                 field=f"{what}", value=name) from None

    def room(self, name: str) -> Room:
        return self._get("room", name)

    def wall(self, wall_id: str) -> Wall:
        return self._get("wall", wall_id)

    def door(self, door_id: str) -> Door:
        return self._get("door", door_id)

    def furniture_item(self, furniture_id: str) -> Furniture:
        return self._get("furniture", furniture_id)

    def place(self, name: str) -> Place:
        return self._get("place", name)

    def route(self, name: str) -> Route:
        return self._get("route", name)

    def material(self, name: str) -> Material:
        return self._get("material", name)

    @property
    def room_names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.rooms)

    @property
    def delivery_places(self) -> tuple[Place, ...]:
        return tuple(p for p in self.places if p.kind == "delivery")

    @property
    def charger(self) -> Place | None:
        return next((p for p in self.places if p.kind == "charger"), None)

    # -- geometry --------------------------------------------------------------------

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the rooms and the outer faces of the walls."""
        pts = [r.vertices for r in self.rooms]
        for w in self.walls:
            pts.append(box_corners(*_mid(w.start, w.end), w.yaw, w.length + w.thickness, w.thickness))
        allp = np.vstack(pts) if pts else np.zeros((1, 2))
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def room_index_at(self, xs: Any, ys: Any) -> np.ndarray:
        """Vectorised: index into ``rooms`` of the room containing each point, -1 if none.

        Where polygons share an edge the earlier room in the file wins.
        """
        xs = np.asarray(xs, float)
        ys = np.asarray(ys, float)
        out = np.full(np.broadcast(xs, ys).shape, -1, dtype=np.int64)
        for i in range(len(self.rooms) - 1, -1, -1):
            out[self.rooms[i].contains(xs, ys)] = i
        return out

    def rooms_at(self, xs: Any, ys: Any) -> np.ndarray:
        """Vectorised ``room_at``: an object array of room names (None outside every room)."""
        idx = self.room_index_at(xs, ys)
        names = np.array([r.name for r in self.rooms] + [None], dtype=object)
        return names[idx]

    def room_at(self, x: float, y: float) -> str | None:
        """Name of the room or corridor containing (x, y), or None."""
        i = int(self.room_index_at(float(x), float(y)))
        return None if i < 0 else self.rooms[i].name

    def door_intervals(self, wall_id: str, t: float | None = None,
                       which: str = "all") -> list[tuple[float, float]]:
        """Openings (s0, s1) along a wall, sorted. ``which``: "all" doors, "open" at time
        ``t`` (default 0), or "ever_open" (doors open now or later in their schedule)."""
        out = []
        for d in self.doors:
            if d.wall != wall_id:
                continue
            if which == "open" and not d.is_open_at(0.0 if t is None else t):
                continue
            if which == "ever_open" and not d.ever_open:
                continue
            out.append((d.position - d.width / 2, d.position + d.width / 2))
        return sorted(out)

    def wall_segments_with_gaps(self, which: str = "all", t: float | None = None) -> list[WallBox]:
        """Solid wall pieces as boxes with door openings cut out.

        ``which`` selects which doors are cut: "all" doors (the static geometry; door leaves
        are separate bodies), "open" doors at time ``t``, or "ever_open". Above each cut
        door a lintel box from the door height to the wall height is kept.
        """
        boxes: list[WallBox] = []
        for w in self.walls:
            gaps = self.door_intervals(w.id, t=t, which=which)
            s = 0.0
            pieces: list[tuple[float, float, float, float]] = []  # s0, s1, z0, z1
            for g0, g1 in gaps:
                if g0 > s:
                    pieces.append((s, g0, 0.0, w.height))
                s = max(s, g1)
            if s < w.length:
                pieces.append((s, w.length, 0.0, w.height))
            for d in self.doors:
                if d.wall == w.id and d.height < w.height and any(
                    abs(d.position - (g0 + g1) / 2) < 1e-9 for g0, g1 in gaps
                ):
                    pieces.append((d.position - d.width / 2, d.position + d.width / 2, d.height, w.height))
            for s0, s1, z0, z1 in pieces:
                # extend full-height pieces at the wall ends by half a thickness so corners close
                e0 = w.thickness / 2 if (s0 <= 0 and z0 == 0) else 0.0
                e1 = w.thickness / 2 if (s1 >= w.length and z0 == 0) else 0.0
                a, b = s0 - e0, s1 + e1
                if b - a <= 1e-6:
                    continue
                cx, cy = w.point_at((a + b) / 2)
                boxes.append(WallBox(w.id, (cx, cy, (z0 + z1) / 2), ((b - a) / 2, w.thickness / 2, (z1 - z0) / 2),
                                     w.yaw, w.material))
        return boxes

    def door_gaps(self) -> list[tuple[Door, WallBox]]:
        """Each door with the box of its opening (the space a door leaf fills when closed)."""
        out = []
        for d in self.doors:
            w = self.wall(d.wall)
            out.append((d, WallBox(w.id, (d.center[0], d.center[1], d.height / 2),
                                   (d.width / 2, w.thickness / 2, d.height / 2), w.yaw, w.material)))
        return out

    def furniture_boxes(self) -> np.ndarray:
        """(N, 7) array per furniture item: x, y, z_centre, half sx, half sy, half sz, yaw."""
        if not self.furniture:
            return np.zeros((0, 7))
        return np.array([[f.x, f.y, f.size[2] / 2, f.size[0] / 2, f.size[1] / 2, f.size[2] / 2, f.theta]
                         for f in self.furniture], float)

    def decoration_placements(self, offset: float = 0.005) -> list[DecorationPlacement]:
        """Decorations in world coordinates, ``offset`` metres proud of the wall face."""
        out = []
        for w in self.walls:
            nx, ny = w.left_normal
            for dec in w.decorations:
                sgn = 1.0 if dec.side == "left" else -1.0
                px, py = w.point_at(dec.position)
                d = w.thickness / 2 + offset
                out.append(DecorationPlacement(
                    w.id, dec.kind, (px + sgn * d * nx, py + sgn * d * ny, dec.z),
                    math.atan2(sgn * ny, sgn * nx), dec.width, dec.height, dec.texture_key))
        return out

    def object_pose(self, obj: ObjectPlacement) -> tuple[float, float, float, float]:
        """World (x, y, z_of_support_surface, yaw) of an object on its furniture."""
        f = self.furniture_item(obj.furniture)
        c, s = math.cos(f.theta), math.sin(f.theta)
        dx, dy = obj.offset
        return (f.x + c * dx - s * dy, f.y + s * dx + c * dy, f.size[2], f.theta + obj.yaw)

    def with_changes(self, **changes: Any) -> "FloorPlan":
        """A copy with some fields replaced (the plan itself is immutable)."""
        return replace(self, **changes)


# ----------------------------------------------------------------------------- geometry helpers


def _mid(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    return ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)


def point_segment_distance(px: Any, py: Any, a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """Distance from points to the segment a-b (vectorised over points)."""
    px = np.asarray(px, float)
    py = np.asarray(py, float)
    ex, ey = b[0] - a[0], b[1] - a[1]
    l2 = ex * ex + ey * ey
    t = np.clip(((px - a[0]) * ex + (py - a[1]) * ey) / (l2 if l2 > 0 else 1.0), 0.0, 1.0)
    return np.hypot(a[0] + t * ex - px, a[1] + t * ey - py)


# ----------------------------------------------------------------------------- JSON parsing


class _Reader:
    """Typed access to JSON values; every failure names the file, the field and the value."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, field_name: str, value: Any, message: str) -> FloorPlanError:
        return FloorPlanError(message, file=self.file, field=field_name, value=value)

    def obj(self, value: Any, where: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(where, value, "must be an object")
        return value

    def req(self, o: Mapping[str, Any], key: str, where: str) -> Any:
        if key not in o:
            raise FloorPlanError("missing required field", file=self.file, field=f"{where}.{key}")
        return o[key]

    def num(self, value: Any, where: str, *, minimum: float | None = None, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(where, value, "must be a number")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(where, value, "must be finite")
        if positive and v <= 0:
            raise self.fail(where, value, "must be > 0")
        if minimum is not None and v < minimum:
            raise self.fail(where, value, f"must be >= {minimum}")
        return v

    def integer(self, value: Any, where: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, value, "must be an integer")
        return int(value)

    def string(self, value: Any, where: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(where, value, "must be a non-empty string")
        return value

    def boolean(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(where, value, "must be true or false")
        return value

    def choice(self, value: Any, where: str, options: Iterable[str]) -> str:
        options = tuple(options)
        s = self.string(value, where)
        if s not in options:
            raise self.fail(where, value, f"unknown value; expected one of {', '.join(options)}")
        return s

    def vec(self, value: Any, where: str, n: int) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise self.fail(where, value, f"must be a list of {n} numbers")
        return tuple(self.num(v, f"{where}[{i}]") for i, v in enumerate(value))

    def lst(self, value: Any, where: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(where, value, "must be a list")
        return value

    def opt(self, o: Mapping[str, Any], key: str, default: Any) -> Any:
        return o.get(key, default) if o.get(key) is not None else default

    def color(self, value: Any, where: str) -> tuple[int, int, int]:
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise self.fail(where, value, "must be [r, g, b] with 0..255 integers")
        out = []
        for i, c in enumerate(value):
            ci = self.integer(c, f"{where}[{i}]")
            if not 0 <= ci <= 255:
                raise self.fail(f"{where}[{i}]", c, "must be in 0..255")
            out.append(ci)
        return (out[0], out[1], out[2])

    def unknown_keys(self, o: Mapping[str, Any], allowed: Iterable[str], where: str) -> None:
        extra = sorted(set(o) - set(allowed))
        if extra:
            raise self.fail(f"{where}.{extra[0]}", o[extra[0]], "unknown field")


def _unique(r: _Reader, names: Sequence[str], where: str) -> None:
    seen: set[str] = set()
    for i, n in enumerate(names):
        if n in seen:
            raise r.fail(f"{where}[{i}]", n, "duplicate name")
        seen.add(n)


def parse_floorplan(data: Any, file: str | os.PathLike = "<dict>") -> FloorPlan:
    """Build a FloorPlan from parsed JSON, checking fields, types and references.

    Geometric checks (overlapping walls, doors in walls, reachability) are in
    ``validate_floorplan``; ``load_floorplan`` runs both.
    """
    r = _Reader(str(file))
    top = r.obj(data, "<top>")
    r.unknown_keys(top, ("format", "name", "source", "seed", "defaults", "materials", "floor_material",
                         "ceiling_material", "ceiling_height", "rooms", "walls", "doors", "furniture",
                         "lights", "places", "routes", "objects", "people", "comment"), "<top>")
    fmt = r.req(top, "format", "<top>")
    if fmt != FORMAT:
        raise r.fail("format", fmt, f"unsupported format; expected {FORMAT!r}")
    name = r.string(r.req(top, "name", "<top>"), "name")
    source = str(top.get("source", ""))
    seed = r.integer(r.req(top, "seed", "<top>"), "seed")
    defaults = r.obj(top.get("defaults", {}), "defaults")
    r.unknown_keys(defaults, ("wall_thickness", "wall_height", "wall_material", "door_height", "door_width",
                              "light_intensity", "light_z"), "defaults")
    d_thick = r.num(defaults.get("wall_thickness", 0.15), "defaults.wall_thickness", positive=True)
    d_height = r.num(defaults.get("wall_height", 2.6), "defaults.wall_height", positive=True)
    d_wmat = r.string(defaults.get("wall_material", "paint_white"), "defaults.wall_material")
    d_door_h = r.num(defaults.get("door_height", 2.1), "defaults.door_height", positive=True)
    d_door_w = r.num(defaults.get("door_width", 1.0), "defaults.door_width", positive=True)
    d_light_i = r.num(defaults.get("light_intensity", 0.6), "defaults.light_intensity", minimum=0.0)
    ceiling_height = r.num(top.get("ceiling_height", 2.7), "ceiling_height", positive=True)
    d_light_z = r.num(defaults.get("light_z", ceiling_height - 0.05), "defaults.light_z", positive=True)

    # materials
    materials: list[Material] = []
    mats_raw = r.obj(top.get("materials", {}), "materials")
    for mname, m in mats_raw.items():
        where = f"materials.{mname}"
        m = r.obj(m, where)
        r.unknown_keys(m, ("pattern", "color", "color2", "scale", "seed"), where)
        materials.append(Material(
            name=mname,
            pattern=r.choice(m.get("pattern", "plain"), f"{where}.pattern", TEXTURE_PATTERNS),
            color=r.color(m.get("color", [200, 200, 200]), f"{where}.color"),
            color2=r.color(m.get("color2", [160, 160, 160]), f"{where}.color2"),
            scale=r.num(m.get("scale", 1.0), f"{where}.scale", positive=True),
            seed=r.integer(m.get("seed", 0), f"{where}.seed"),
        ))
    mat_names = {m.name for m in materials}

    def mat_ref(value: Any, where: str) -> str:
        s = r.string(value, where)
        if s not in mat_names:
            raise r.fail(where, value, "unknown material (not in 'materials')")
        return s

    floor_material = mat_ref(top["floor_material"], "floor_material") if top.get("floor_material") else None
    ceiling_material = mat_ref(top["ceiling_material"], "ceiling_material") if top.get("ceiling_material") else None
    if d_wmat not in mat_names and materials:
        raise r.fail("defaults.wall_material", d_wmat, "unknown material (not in 'materials')")

    # rooms
    rooms = []
    for i, ro in enumerate(r.lst(r.req(top, "rooms", "<top>"), "rooms")):
        where = f"rooms[{i}]"
        ro = r.obj(ro, where)
        r.unknown_keys(ro, ("name", "kind", "polygon", "floor_material"), where)
        poly_raw = r.lst(r.req(ro, "polygon", where), f"{where}.polygon")
        if len(poly_raw) < 3:
            raise r.fail(f"{where}.polygon", poly_raw, "needs at least 3 points")
        poly = tuple(r.vec(p, f"{where}.polygon[{j}]", 2) for j, p in enumerate(poly_raw))
        room = Room(
            name=r.string(r.req(ro, "name", where), f"{where}.name"),
            kind=r.choice(r.req(ro, "kind", where), f"{where}.kind", ROOM_KINDS),
            polygon=poly,  # type: ignore[arg-type]
            floor_material=mat_ref(ro["floor_material"], f"{where}.floor_material") if ro.get("floor_material") else None,
        )
        if room.area < 1e-6:
            raise r.fail(f"{where}.polygon", poly_raw, "has zero area")
        rooms.append(room)
    if not rooms:
        raise r.fail("rooms", [], "needs at least one room")
    _unique(r, [x.name for x in rooms], "rooms")

    # walls
    walls = []
    for i, wo in enumerate(r.lst(r.req(top, "walls", "<top>"), "walls")):
        where = f"walls[{i}]"
        wo = r.obj(wo, where)
        r.unknown_keys(wo, ("id", "start", "end", "thickness", "height", "material", "decorations"), where)
        start = r.vec(r.req(wo, "start", where), f"{where}.start", 2)
        end = r.vec(r.req(wo, "end", where), f"{where}.end", 2)
        if math.hypot(end[0] - start[0], end[1] - start[1]) < 1e-6:
            raise r.fail(f"{where}.end", list(end), "wall has zero length")
        wall_mat = mat_ref(wo["material"], f"{where}.material") if wo.get("material") else d_wmat
        w = Wall(
            id=r.string(r.req(wo, "id", where), f"{where}.id"),
            start=start, end=end,  # type: ignore[arg-type]
            thickness=r.num(wo.get("thickness", d_thick), f"{where}.thickness", positive=True),
            height=r.num(wo.get("height", d_height), f"{where}.height", positive=True),
            material=wall_mat,
        )
        decs = []
        for j, do in enumerate(r.lst(wo.get("decorations", []), f"{where}.decorations")):
            dw = f"{where}.decorations[{j}]"
            do = r.obj(do, dw)
            r.unknown_keys(do, ("kind", "position", "side", "width", "height", "z", "seed", "material"), dw)
            dec = Decoration(
                kind=r.choice(r.req(do, "kind", dw), f"{dw}.kind", DECORATION_KINDS),
                position=r.num(r.req(do, "position", dw), f"{dw}.position"),
                side=r.choice(r.req(do, "side", dw), f"{dw}.side", ("left", "right")),
                width=r.num(r.req(do, "width", dw), f"{dw}.width", positive=True),
                height=r.num(r.req(do, "height", dw), f"{dw}.height", positive=True),
                z=r.num(r.req(do, "z", dw), f"{dw}.z", positive=True),
                seed=r.integer(do.get("seed", 0), f"{dw}.seed"),
                material=mat_ref(do["material"], f"{dw}.material") if do.get("material") else None,
            )
            if dec.position - dec.width / 2 < -1e-9 or dec.position + dec.width / 2 > w.length + 1e-9:
                raise r.fail(f"{dw}.position", dec.position, f"decoration sticks out of the wall (length {w.length:.3f})")
            if dec.z - dec.height / 2 < 0 or dec.z + dec.height / 2 > w.height + 1e-9:
                raise r.fail(f"{dw}.z", dec.z, f"decoration sticks out of the wall (height {w.height:.3f})")
            decs.append(dec)
        walls.append(replace(w, decorations=tuple(decs)))
    _unique(r, [w.id for w in walls], "walls")
    wall_by_id = {w.id: w for w in walls}

    # doors
    doors = []
    for i, do in enumerate(r.lst(top.get("doors", []), "doors")):
        where = f"doors[{i}]"
        do = r.obj(do, where)
        r.unknown_keys(do, ("id", "wall", "position", "center", "width", "height", "open", "schedule"), where)
        wid = r.string(r.req(do, "wall", where), f"{where}.wall")
        if wid not in wall_by_id:
            raise r.fail(f"{where}.wall", wid, "door is not in a wall: no wall with that id")
        w = wall_by_id[wid]
        width = r.num(do.get("width", d_door_w), f"{where}.width", positive=True)
        if "position" in do:
            pos = r.num(do["position"], f"{where}.position")
        elif "center" in do:
            c = r.vec(do["center"], f"{where}.center", 2)
            dx, dy = w.direction
            pos = (c[0] - w.start[0]) * dx + (c[1] - w.start[1]) * dy
            off = abs(-(c[0] - w.start[0]) * dy + (c[1] - w.start[1]) * dx)
            if off > w.thickness / 2 + 1e-6:
                raise r.fail(f"{where}.center", list(c),
                             f"door is not in wall {wid!r}: {off:.3f} m off its centre line")
        else:
            raise FloorPlanError("missing required field (give 'position' or 'center')", file=r.file,
                                 field=f"{where}.position")
        if pos - width / 2 < -1e-6 or pos + width / 2 > w.length + 1e-6:
            raise r.fail(f"{where}.position", pos,
                         f"door is not in wall {wid!r}: opening [{pos - width / 2:.3f}, {pos + width / 2:.3f}] "
                         f"outside [0, {w.length:.3f}]")
        sched_raw = r.lst(do.get("schedule", []), f"{where}.schedule")
        sched = tuple(r.num(t, f"{where}.schedule[{j}]", minimum=0.0) for j, t in enumerate(sched_raw))
        if any(b <= a for a, b in zip(sched, sched[1:])):
            raise r.fail(f"{where}.schedule", list(sched), "toggle times must be strictly increasing")
        height = r.num(do.get("height", d_door_h), f"{where}.height", positive=True)
        doors.append(Door(
            id=r.string(r.req(do, "id", where), f"{where}.id"), wall=wid, position=pos, width=width,
            height=min(height, w.height), open=r.boolean(do.get("open", True), f"{where}.open"),
            schedule=sched, center=w.point_at(pos), yaw=w.yaw,
        ))
    _unique(r, [d.id for d in doors], "doors")

    # furniture
    furniture = []
    for i, fo in enumerate(r.lst(top.get("furniture", []), "furniture")):
        where = f"furniture[{i}]"
        fo = r.obj(fo, where)
        r.unknown_keys(fo, ("id", "type", "pose", "size", "material", "movable"), where)
        ftype = r.string(r.req(fo, "type", where), f"{where}.type")
        if ftype not in FURNITURE_TYPES:
            raise r.fail(f"{where}.type", ftype,
                         f"unknown furniture type; expected one of {', '.join(FURNITURE_TYPES)}")
        pose = r.vec(r.req(fo, "pose", where), f"{where}.pose", 3)
        size = r.vec(fo["size"], f"{where}.size", 3) if "size" in fo else FURNITURE_TYPES[ftype]
        for j, s in enumerate(size):
            if s <= 0:
                raise r.fail(f"{where}.size[{j}]", s, "must be > 0")
        furniture.append(Furniture(
            id=r.string(r.req(fo, "id", where), f"{where}.id"), type=ftype, x=pose[0], y=pose[1], theta=pose[2],
            size=size,  # type: ignore[arg-type]
            material=mat_ref(fo["material"], f"{where}.material") if fo.get("material") else None,
            movable=r.boolean(fo.get("movable", False), f"{where}.movable"),
        ))
    _unique(r, [f.id for f in furniture], "furniture")

    # lights
    lights = []
    for i, lo in enumerate(r.lst(top.get("lights", []), "lights")):
        where = f"lights[{i}]"
        lo = r.obj(lo, where)
        r.unknown_keys(lo, ("id", "position", "intensity"), where)
        p = r.req(lo, "position", where)
        if isinstance(p, list) and len(p) == 2:
            p = [p[0], p[1], d_light_z]
        pos3 = r.vec(p, f"{where}.position", 3)
        lights.append(Light(id=r.string(r.req(lo, "id", where), f"{where}.id"), x=pos3[0], y=pos3[1], z=pos3[2],
                            intensity=r.num(lo.get("intensity", d_light_i), f"{where}.intensity", minimum=0.0)))
    _unique(r, [x.id for x in lights], "lights")

    # places
    places = []
    for i, po in enumerate(r.lst(top.get("places", []), "places")):
        where = f"places[{i}]"
        po = r.obj(po, where)
        r.unknown_keys(po, ("name", "pose", "kind"), where)
        pose = r.vec(r.req(po, "pose", where), f"{where}.pose", 3)
        places.append(Place(name=r.string(r.req(po, "name", where), f"{where}.name"), x=pose[0], y=pose[1],
                            theta=pose[2], kind=r.choice(po.get("kind", "other"), f"{where}.kind", PLACE_KINDS)))
    _unique(r, [p.name for p in places], "places")
    place_by_name = {p.name: p for p in places}

    # routes
    routes = []
    for i, ro in enumerate(r.lst(top.get("routes", []), "routes")):
        where = f"routes[{i}]"
        ro = r.obj(ro, where)
        r.unknown_keys(ro, ("name", "waypoints", "loop", "revisit_from", "description"), where)
        wps_raw = r.lst(r.req(ro, "waypoints", where), f"{where}.waypoints")
        if len(wps_raw) < 2:
            raise r.fail(f"{where}.waypoints", wps_raw, "needs at least 2 waypoints")
        wps = []
        for j, wp in enumerate(wps_raw):
            if isinstance(wp, str):
                if wp not in place_by_name:
                    raise r.fail(f"{where}.waypoints[{j}]", wp, "unknown place name")
                p = place_by_name[wp]
                wps.append((p.x, p.y))
            else:
                wps.append(r.vec(wp, f"{where}.waypoints[{j}]", 2))
        rv = ro.get("revisit_from")
        if rv is not None:
            rv = r.integer(rv, f"{where}.revisit_from")
            if not 0 < rv < len(wps):
                raise r.fail(f"{where}.revisit_from", rv, f"must index a waypoint in 1..{len(wps) - 1}")
        routes.append(Route(name=r.string(r.req(ro, "name", where), f"{where}.name"), waypoints=tuple(wps),
                            loop=r.boolean(ro.get("loop", False), f"{where}.loop"), revisit_from=rv,
                            description=str(ro.get("description", ""))))
    _unique(r, [x.name for x in routes], "routes")

    # objects
    furn_ids = {f.id for f in furniture}
    objects = []
    for i, oo in enumerate(r.lst(top.get("objects", []), "objects")):
        where = f"objects[{i}]"
        oo = r.obj(oo, where)
        r.unknown_keys(oo, ("name", "furniture", "offset", "yaw"), where)
        fid = r.string(r.req(oo, "furniture", where), f"{where}.furniture")
        if fid not in furn_ids:
            raise r.fail(f"{where}.furniture", fid, "unknown furniture id")
        objects.append(ObjectPlacement(name=r.string(r.req(oo, "name", where), f"{where}.name"), furniture=fid,
                                       offset=r.vec(oo.get("offset", [0.0, 0.0]), f"{where}.offset", 2),  # type: ignore[arg-type]
                                       yaw=r.num(oo.get("yaw", 0.0), f"{where}.yaw")))
    _unique(r, [o.name for o in objects], "objects")

    # people
    people = []
    for i, pe in enumerate(r.lst(top.get("people", []), "people")):
        where = f"people[{i}]"
        pe = r.obj(pe, where)
        r.unknown_keys(pe, ("id", "path", "speed", "loop", "radius", "height", "start_time"), where)
        path_raw = r.lst(r.req(pe, "path", where), f"{where}.path")
        if len(path_raw) < 2:
            raise r.fail(f"{where}.path", path_raw, "needs at least 2 points")
        path = []
        for j, wp in enumerate(path_raw):
            if isinstance(wp, str):
                if wp not in place_by_name:
                    raise r.fail(f"{where}.path[{j}]", wp, "unknown place name")
                path.append((place_by_name[wp].x, place_by_name[wp].y))
            else:
                path.append(r.vec(wp, f"{where}.path[{j}]", 2))
        people.append(Person(
            id=r.string(r.req(pe, "id", where), f"{where}.id"), path=tuple(path),  # type: ignore[arg-type]
            speed=r.num(pe.get("speed", 1.0), f"{where}.speed", positive=True),
            loop=r.boolean(pe.get("loop", True), f"{where}.loop"),
            radius=r.num(pe.get("radius", 0.25), f"{where}.radius", positive=True),
            height=r.num(pe.get("height", 1.7), f"{where}.height", positive=True),
            start_time=r.num(pe.get("start_time", 0.0), f"{where}.start_time", minimum=0.0),
        ))
    _unique(r, [p.id for p in people], "people")

    return FloorPlan(name=name, source=source, rooms=tuple(rooms), walls=tuple(walls), doors=tuple(doors),
                     furniture=tuple(furniture), lights=tuple(lights), places=tuple(places), routes=tuple(routes),
                     objects=tuple(objects), people=tuple(people), seed=seed, materials=tuple(materials),
                     floor_material=floor_material, ceiling_material=ceiling_material,
                     ceiling_height=ceiling_height, file=str(file))


# ----------------------------------------------------------------------------- validation


def _walls_overlap(a: Wall, b: Wall, tol: float = 1e-3) -> float:
    """Length over which two walls run on top of each other (0 if they only meet or cross)."""
    ad, bd = np.array(a.direction), np.array(b.direction)
    if abs(ad[0] * bd[1] - ad[1] * bd[0]) > math.sin(math.radians(1.0)):
        return 0.0  # not parallel: they meet or cross at a junction
    n = np.array([-ad[1], ad[0]])
    sep = abs(float(np.dot(np.array(b.start) - np.array(a.start), n)))
    if sep >= (a.thickness + b.thickness) / 2 - tol:
        return 0.0
    s0 = float(np.dot(np.array(b.start) - np.array(a.start), ad))
    s1 = float(np.dot(np.array(b.end) - np.array(a.start), ad))
    lo, hi = max(0.0, min(s0, s1)), min(a.length, max(s0, s1))
    # collinear walls meeting end to end share at most a half thickness at the joint
    return max(0.0, hi - lo - max(a.thickness, b.thickness) / 2 - tol)


def validate_floorplan(plan: FloorPlan, config: ValidationConfig | None = None) -> None:
    """Raise FloorPlanError for geometric problems: overlapping walls, doors that do not
    fit their wall or are too narrow, overlapping doors, places or route waypoints inside
    a wall or furniture or unreachable, route segments the robot cannot drive, objects
    off their furniture."""
    cfg = config or ValidationConfig()
    file = plan.file
    walls = plan.walls

    # the plan's extent (rooms and walls, as ``bounds``): the occupancy grid of the checks
    # below, and the simulator's, must fit in memory
    xmin, ymin, xmax, ymax = plan.bounds
    if not (max(xmax - xmin, ymax - ymin) <= cfg.max_extent_m):
        parts = [(f"rooms[{i}].polygon", r.vertices) for i, r in enumerate(plan.rooms)]
        parts += [(f"walls[{i}]", box_corners(*_mid(w.start, w.end), w.yaw, w.length + w.thickness, w.thickness))
                  for i, w in enumerate(walls)]
        centre = np.median(np.vstack([pts for _, pts in parts]), axis=0)
        field, pts = max(parts, key=lambda fp: float(np.nan_to_num(np.abs(fp[1] - centre), nan=np.inf).max()))
        raise FloorPlanError(f"the plan spans {xmax - xmin:.4g} x {ymax - ymin:.4g} m, more than "
                             f"{cfg.max_extent_m:g} m", file=file, field=field,
                             value=[[round(float(v), 3) for v in q] for q in np.asarray(pts)[:4]])

    # overlapping walls (pairwise over parallel walls; plans have ~100 walls)
    for i in range(len(walls)):
        for j in range(i + 1, len(walls)):
            ov = _walls_overlap(walls[i], walls[j])
            if ov > 0:
                raise FloorPlanError(f"overlaps wall {walls[i].id!r} over {ov:.3f} m", file=file,
                                     field=f"walls[{j}].id", value=walls[j].id)

    # doors: width, and no two openings overlapping on a wall
    for i, d in enumerate(plan.doors):
        if d.width < cfg.min_door_width - 1e-9:
            raise FloorPlanError(f"door narrower than {cfg.min_door_width} m", file=file,
                                 field=f"doors[{i}].width", value=d.width)
    for w in walls:
        ivs = sorted((d.position - d.width / 2, d.position + d.width / 2, k) for k, d in enumerate(plan.doors)
                     if d.wall == w.id)
        for (a0, a1, _), (b0, b1, k) in zip(ivs, ivs[1:]):
            if b0 < a1 - 1e-9:
                raise FloorPlanError(f"door overlaps another door in wall {w.id!r}", file=file,
                                     field=f"doors[{k}].position", value=plan.doors[k].position)

    # decorations must not cover a door opening
    for wi, w in enumerate(walls):
        for di, dec in enumerate(w.decorations):
            for d in plan.doors:
                if (d.wall == w.id and dec.position - dec.width / 2 < d.position + d.width / 2
                        and dec.position + dec.width / 2 > d.position - d.width / 2 and dec.z - dec.height / 2 < d.height):
                    raise FloorPlanError(f"decoration covers door {d.id!r}", file=file,
                                         field=f"walls[{wi}].decorations[{di}].position", value=dec.position)

    # objects must stand on their furniture's top
    for i, o in enumerate(plan.objects):
        f = plan.furniture_item(o.furniture)
        if abs(o.offset[0]) > f.size[0] / 2 or abs(o.offset[1]) > f.size[1] / 2:
            raise FloorPlanError(f"object is off its furniture {f.id!r} (size {f.size[0]} x {f.size[1]})",
                                 file=file, field=f"objects[{i}].offset", value=list(o.offset))

    if cfg.check_reachability:
        check_drivable(plan, cfg)


# ----------------------------------------------------------------------------- loading and saving


def builtin_floorplans() -> list[str]:
    """Names of the floor plans shipped in ``assets/floors``."""
    return sorted(p.stem for p in assets.path("floors").glob("*.json"))


def resolve_floorplan_path(name_or_path: str | os.PathLike) -> Path:
    """A built-in name ("office_small") or a path to a JSON file."""
    s = str(name_or_path)
    p = Path(s)
    if p.suffix == ".json" or os.sep in s or "/" in s:
        if not p.is_file():
            raise FloorPlanError("floor-plan file not found", file=s)
        return p
    builtin = assets.path("floors", f"{s}.json")
    if builtin.is_file():
        return builtin
    if p.is_file():
        return p
    raise FloorPlanError(f"unknown floor plan (built-in: {', '.join(builtin_floorplans())})", file=s)


def load_floorplan(name_or_path: str | os.PathLike, *, validate: bool = True,
                   config: ValidationConfig | None = None) -> FloorPlan:
    """Load and validate a floor plan by built-in name or file path."""
    path = resolve_floorplan_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise FloorPlanError(f"cannot read: {e}", file=path) from None
    except UnicodeDecodeError as e:
        raise FloorPlanError(f"not UTF-8 text (byte {e.start}: {e.reason})", file=path) from None
    try:
        data = json.loads(text, parse_constant=lambda c: float(c))
    except json.JSONDecodeError as e:
        raise FloorPlanError(f"invalid JSON: {e.msg} at line {e.lineno} column {e.colno}", file=path) from None
    plan = parse_floorplan(data, file=path)
    if validate:
        validate_floorplan(plan, config)
    return plan


def floorplan_to_dict(plan: FloorPlan) -> dict[str, Any]:
    """The JSON form of a plan (``parse_floorplan`` of it gives the same plan back)."""

    def lst(t: Iterable[Any]) -> list[Any]:
        return [list(x) if isinstance(x, tuple) else x for x in t]

    out: dict[str, Any] = {"format": FORMAT, "name": plan.name, "source": plan.source, "seed": plan.seed,
                           "ceiling_height": plan.ceiling_height}
    out["materials"] = {m.name: {"pattern": m.pattern, "color": list(m.color), "color2": list(m.color2),
                                 "scale": m.scale, "seed": m.seed} for m in plan.materials}
    if plan.floor_material:
        out["floor_material"] = plan.floor_material
    if plan.ceiling_material:
        out["ceiling_material"] = plan.ceiling_material
    if plan.materials:
        out["defaults"] = {"wall_material": plan.walls[0].material if plan.walls else plan.materials[0].name}
    out["rooms"] = [{"name": r.name, "kind": r.kind, "polygon": lst(r.polygon),
                     **({"floor_material": r.floor_material} if r.floor_material else {})} for r in plan.rooms]
    known = {m.name for m in plan.materials}
    out["walls"] = [{"id": w.id, "start": list(w.start), "end": list(w.end), "thickness": w.thickness,
                     "height": w.height, **({"material": w.material} if w.material in known else {}),
                     "decorations": [{"kind": d.kind, "position": d.position, "side": d.side, "width": d.width,
                                      "height": d.height, "z": d.z, "seed": d.seed,
                                      **({"material": d.material} if d.material else {})} for d in w.decorations]}
                    for w in plan.walls]
    out["doors"] = [{"id": d.id, "wall": d.wall, "position": d.position, "width": d.width, "height": d.height,
                     "open": d.open, "schedule": list(d.schedule)} for d in plan.doors]
    out["furniture"] = [{"id": f.id, "type": f.type, "pose": [f.x, f.y, f.theta], "size": list(f.size),
                         "movable": f.movable, **({"material": f.material} if f.material else {})}
                        for f in plan.furniture]
    out["lights"] = [{"id": li.id, "position": [li.x, li.y, li.z], "intensity": li.intensity} for li in plan.lights]
    out["places"] = [{"name": p.name, "pose": [p.x, p.y, p.theta], "kind": p.kind} for p in plan.places]
    out["routes"] = [{"name": r.name, "waypoints": lst(r.waypoints), "loop": r.loop, "revisit_from": r.revisit_from,
                      "description": r.description} for r in plan.routes]
    out["objects"] = [{"name": o.name, "furniture": o.furniture, "offset": list(o.offset), "yaw": o.yaw}
                      for o in plan.objects]
    out["people"] = [{"id": p.id, "path": lst(p.path), "speed": p.speed, "loop": p.loop, "radius": p.radius,
                      "height": p.height, "start_time": p.start_time} for p in plan.people]
    return out


def save_floorplan(plan: FloorPlan, path: str | os.PathLike) -> Path:
    """Write a plan as JSON atomically (temporary file, then rename)."""
    path = Path(path)
    return write_text_atomic(path, json.dumps(floorplan_to_dict(plan), indent=1) + "\n")


__all__ = [
    "FORMAT", "ROOM_KINDS", "PLACE_KINDS", "DECORATION_KINDS", "TEXTURE_PATTERNS", "FURNITURE_TYPES",
    "ValidationConfig", "Material", "Room", "Decoration", "Wall", "Door", "Furniture", "Light", "Place", "Route",
    "ObjectPlacement", "Person", "WallBox", "DecorationPlacement", "FloorPlan", "FloorPlanError",
    "parse_floorplan", "validate_floorplan", "load_floorplan", "save_floorplan", "floorplan_to_dict",
    "builtin_floorplans", "resolve_floorplan_path", "point_segment_distance",
]
