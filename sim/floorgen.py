"""Random office floors from a seed, valid by construction and checked like files.

Layout: a main corridor running west-east with rooms on both sides and, optionally, a
second corridor along the east end with a row of rooms off it. Every room has a door
onto a corridor (so every room is reachable); some neighbours also share a door, some of
which change state on a schedule. Furniture stands in a band along each room's walls
(kept clear in front of doors), with an optional island in the middle; the free ring
between them carries the route, so the ``tour`` loop (corridor -> each room's ring ->
corridor) keeps >= 0.55 m from everything. Same seed, same plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.floorplan import FORMAT, FloorPlan, ValidationConfig, parse_floorplan, validate_floorplan

ROOM_KIND_WEIGHTS = {"office": 3, "open_plan": 3, "cubicles": 2, "lab": 2, "room": 1, "kitchen": 1}
OBJECT_NAMES = ("cup", "book", "rice", "soda_can", "zip_disks", "mug", "tin", "cereal_box")  # meshes in assets/objects


@dataclass(frozen=True)
class FloorGenConfig:
    """Sizes and counts of generated floors (metres)."""

    rooms_per_side: tuple[int, int] = (2, 5)
    room_width: tuple[float, float] = (4.5, 8.0)
    room_depth: tuple[float, float] = (5.0, 7.5)
    corridor_width: tuple[float, float] = (1.8, 2.4)
    east_corridor_probability: float = 0.5
    wall_thickness: float = 0.15
    wall_height: float = 2.6
    band: float = 1.35  # depth of the furniture band along walls
    ring_clearance: float = 0.55  # route ring distance from the band
    delivery_places: int = 6
    charger: bool = True
    interior_door_probability: float = 0.35
    people: int = 1
    objects: int = 4


_PAINTS = [((232, 230, 224), (220, 218, 212)), ((226, 214, 180), (214, 200, 166)), ((176, 196, 168), (166, 186, 158)),
           ((170, 190, 214), (160, 180, 204)), ((236, 196, 160), (226, 186, 150)), ((200, 200, 206), (186, 186, 192))]
_FLOORS = [("carpet", (70, 86, 120), (58, 72, 104)), ("carpet", (110, 110, 106), (96, 96, 92)),
           ("carpet", (116, 92, 70), (100, 80, 60)), ("tiles", (196, 190, 170), (176, 170, 150)),
           ("checker", (210, 210, 214), (150, 160, 170)), ("carpet", (72, 104, 80), (60, 90, 68))]
_PANELS = [(40, 90, 170), (230, 130, 40), (60, 150, 80), (120, 70, 150), (230, 200, 60), (190, 40, 40), (30, 140, 140)]


class _Gen:
    """Accumulates the JSON form of one floor."""

    def __init__(self, seed: int, cfg: FloorGenConfig) -> None:
        self.rng = np.random.default_rng(seed)
        self.cfg = cfg
        self.seed = seed
        self.t = cfg.wall_thickness
        self.d: dict[str, Any] = {
            "format": FORMAT, "name": f"generated_{seed}", "seed": int(seed),
            "source": f"sim.floorgen.generate_floorplan(seed={seed})",
            "defaults": {"wall_thickness": cfg.wall_thickness, "wall_height": cfg.wall_height,
                         "wall_material": "paint_0"},
            "ceiling_height": cfg.wall_height + 0.1,
            "materials": {}, "rooms": [], "walls": [], "doors": [], "furniture": [], "lights": [],
            "places": [], "routes": [], "objects": [], "people": [],
        }
        self.n = 0
        self.rooms: list[dict[str, Any]] = []  # internal room records

    def uid(self, prefix: str) -> str:
        self.n += 1
        return f"{prefix}_{self.n}"

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    # -- materials -------------------------------------------------------------------

    def materials(self) -> None:
        m = self.d["materials"]
        base = self.seed * 100
        for i, (c1, c2) in enumerate(_PAINTS):
            m[f"paint_{i}"] = {"pattern": "plain" if i % 2 == 0 else "noise", "color": list(c1), "color2": list(c2),
                               "seed": base + i}
        for i, (pat, c1, c2) in enumerate(_FLOORS):
            m[f"floor_{i}"] = {"pattern": pat, "color": list(c1), "color2": list(c2), "scale": 2.0,
                               "seed": base + 20 + i}
        for i, c in enumerate(_PANELS):
            m[f"panel_{i}"] = {"pattern": "plain" if i % 3 else "stripes", "color": list(c),
                               "color2": [min(255, v + 40) for v in c], "scale": 0.5, "seed": base + 40 + i}
        m["wood"] = {"pattern": "wood", "color": [160, 118, 72], "color2": [130, 92, 54], "seed": base + 60}
        m["metal"] = {"pattern": "noise", "color": [140, 144, 150], "color2": [120, 124, 130], "seed": base + 61}
        m["fabric"] = {"pattern": "noise", "color": [60, 80, 140], "color2": [48, 64, 120], "seed": base + 62}
        m["lino"] = {"pattern": "tiles", "color": [200, 196, 184], "color2": [180, 176, 164], "scale": 1.2,
                     "seed": base + 63}
        m["ceiling"] = {"pattern": "tiles", "color": [238, 238, 234], "color2": [220, 220, 216], "scale": 1.2,
                        "seed": base + 64}
        self.d["floor_material"] = "lino"
        self.d["ceiling_material"] = "ceiling"

    # -- geometry --------------------------------------------------------------------

    def split(self, total: float, lo: float, hi: float) -> list[float]:
        """Cut ``total`` into pieces each within [lo, hi]."""
        n_min = max(1, math.ceil(total / hi - 1e-9))
        n_max = max(n_min, math.floor(total / lo + 1e-9))
        n = int(self.rng.integers(n_min, n_max + 1))
        spare = total - n * lo
        w = self.rng.dirichlet(np.ones(n)) * spare + lo
        w = np.minimum(w, hi)
        w *= total / w.sum()
        return [float(v) for v in w]

    def wall(self, wid: str, a: tuple[float, float], b: tuple[float, float], material: str | None = None) -> str:
        w = {"id": wid, "start": [round(a[0], 4), round(a[1], 4)], "end": [round(b[0], 4), round(b[1], 4)],
             "decorations": []}
        if material:
            w["material"] = material
        self.d["walls"].append(w)
        return wid

    def room(self, name: str, kind: str, x0: float, y0: float, x1: float, y1: float, door_face: str | None) -> dict:
        rec = {"name": name, "kind": kind, "rect": (x0, y0, x1, y1), "door_face": door_face, "doors": []}
        entry = {"name": name, "kind": kind,
                 "polygon": [[round(x0, 4), round(y0, 4)], [round(x1, 4), round(y0, 4)], [round(x1, 4), round(y1, 4)],
                             [round(x0, 4), round(y1, 4)]]}
        if kind != "corridor":
            entry["floor_material"] = f"floor_{int(self.rng.integers(len(_FLOORS)))}"
        self.d["rooms"].append(entry)
        if kind != "corridor":
            self.rooms.append(rec)
        return rec

    def door(self, wall: str, center: tuple[float, float], width: float, open_: bool = True,
             schedule: tuple[float, ...] = ()) -> dict:
        d = {"id": self.uid("door"), "wall": wall, "center": [round(center[0], 4), round(center[1], 4)],
             "width": round(width, 3), "open": open_, "schedule": [round(s, 2) for s in schedule]}
        self.d["doors"].append(d)
        return d

    def ring(self, rec: dict) -> tuple[float, float, float, float]:
        """The free rectangle whose boundary the route follows inside a room."""
        x0, y0, x1, y1 = rec["rect"]
        m = self.t / 2 + self.cfg.band + self.cfg.ring_clearance
        rx0, rx1, ry0, ry1 = x0 + m, x1 - m, y0 + m, y1 - m
        if rx1 < rx0:
            rx0 = rx1 = (x0 + x1) / 2
        if ry1 < ry0:
            ry0 = ry1 = (y0 + y1) / 2
        return rx0, ry0, rx1, ry1


def _kind(rng: np.random.Generator, have_kitchen: bool) -> str:
    kinds = [k for k in ROOM_KIND_WEIGHTS if not (k == "kitchen" and have_kitchen)]
    w = np.array([ROOM_KIND_WEIGHTS[k] for k in kinds], float)
    return str(rng.choice(kinds, p=w / w.sum()))


def _face_frames(rect: tuple[float, float, float, float], t: float):
    """Per face of a room: (name, start point, direction, inward normal, length) of its inner face."""
    x0, y0, x1, y1 = rect
    h = t / 2
    return [
        ("S", (x0 + h, y0 + h), (1.0, 0.0), (0.0, 1.0), x1 - x0 - t),
        ("N", (x1 - h, y1 - h), (-1.0, 0.0), (0.0, -1.0), x1 - x0 - t),
        ("W", (x0 + h, y1 - h), (0.0, -1.0), (1.0, 0.0), y1 - y0 - t),
        ("E", (x1 - h, y0 + h), (0.0, 1.0), (-1.0, 0.0), y1 - y0 - t),
    ]


def _furnish(g: _Gen, rec: dict) -> list[str]:
    """Fill the wall band of a room by its kind; returns ids of flat-topped pieces."""
    cfg, rng = g.cfg, g.rng
    kind = rec["kind"]
    flat: list[str] = []
    menu = {
        "office": [("desk", 1.6, 0.8, True), ("bookcase", 0.9, 0.35, False), ("cabinet", 0.8, 0.5, False),
                   ("plant", 0.45, 0.45, False), ("sofa", 2.0, 0.85, False)],
        "open_plan": [("desk", 1.6, 0.8, True), ("desk", 1.6, 0.8, True), ("printer", 0.7, 0.6, False),
                      ("plant", 0.45, 0.45, False), ("shelf", 1.0, 0.4, False)],
        "lab": [("lab_bench", 2.4, 0.9, False), ("shelf", 1.0, 0.4, False), ("cabinet", 0.8, 0.5, False),
                ("fridge", 0.7, 0.7, False)],
        "kitchen": [("counter", 2.4, 0.65, False), ("fridge", 0.7, 0.7, False), ("bin", 0.35, 0.35, False)],
        "room": [("bookcase", 0.9, 0.35, False), ("plant", 0.45, 0.45, False), ("cabinet", 0.8, 0.5, False),
                 ("whiteboard_stand", 1.5, 0.5, False)],
    }
    for face, (sx, sy), (dx, dy), (nx, ny), length in _face_frames(rec["rect"], g.t):
        theta = math.atan2(ny, nx) - math.pi / 2  # furniture local +y points into the room
        # keep door zones clear: intervals along this face
        zones = []
        for d in rec["doors"]:
            cx, cy = d["center"]
            if abs((cx - sx) * nx + (cy - sy) * ny) < g.t:  # door on this face's wall line
                s = (cx - sx) * dx + (cy - sy) * dy
                zones.append((s - d["width"] / 2 - 0.6, s + d["width"] / 2 + 0.6))
        lo = 0.05 if face in ("S", "N") else cfg.band + 0.05
        hi = length - lo

        def free(a: float, b: float) -> bool:
            return a >= lo and b <= hi and not any(a < z1 and b > z0 for z0, z1 in zones)

        def put(ftype: str, s_mid: float, depth_mid: float, rot: float = 0.0, size=None, material=None,
                movable=False) -> str:
            x = sx + s_mid * dx + depth_mid * nx
            y = sy + s_mid * dy + depth_mid * ny
            f = {"id": g.uid(ftype), "type": ftype, "pose": [round(x, 4), round(y, 4), round(theta + rot, 6)]}
            if size:
                f["size"] = [round(v, 3) for v in size]
            if material:
                f["material"] = material
            if movable:
                f["movable"] = True
            g.d["furniture"].append(f)
            return f["id"]

        if kind == "cubicles" and face in ("S", "N"):
            unit = 2.4
            s = lo + 0.1
            while s + unit <= hi:
                if free(s - 0.05, s + unit + 0.05):
                    put("cubicle_partition", s, 0.01 + 0.65, math.pi / 2, size=(1.3, 0.06, 1.5), material="fabric")
                    put("cubicle_partition", s + unit, 0.01 + 0.65, math.pi / 2, size=(1.3, 0.06, 1.5), material="fabric")
                    flat.append(put("desk", s + unit / 2, 0.01 + 0.4, size=(1.6, 0.8, 0.74), material="wood"))
                    put("chair", s + unit / 2, 1.07, float(rng.uniform(-0.3, 0.3)) + math.pi, material="fabric",
                        movable=True)
                    s += unit
                else:
                    s += 0.3
            continue
        items = menu.get(kind if kind != "cubicles" else "office", menu["office"])
        s = lo + float(rng.uniform(0.0, 0.6))
        while s < hi:
            ftype, ln, dp, chair = items[int(rng.integers(len(items)))]
            if free(s, s + ln):
                fid = put(ftype, s + ln / 2, 0.01 + dp / 2, material="wood" if ftype in ("desk", "bookcase") else "metal")
                if ftype in ("desk", "lab_bench", "counter", "cabinet"):
                    flat.append(fid)
                if chair:
                    put("chair", s + ln / 2 + float(rng.uniform(-0.2, 0.2)), 1.07, math.pi + float(rng.uniform(-0.4, 0.4)),
                        material="fabric", movable=True)
                s += ln + float(rng.uniform(0.1, 0.9))
            else:
                s += 0.3
    # an island in the middle of the ring
    rx0, ry0, rx1, ry1 = g.ring(rec)
    iw, ih = rx1 - rx0 - 1.2, ry1 - ry0 - 1.2
    if iw >= 0.8 and ih >= 0.8 and kind != "cubicles":
        ftype = {"lab": "lab_bench", "kitchen": "table", "room": "table", "office": "table", "open_plan": "desk"}[kind]
        sx, sy = min(iw, 2.4 if ftype != "desk" else 1.6), min(ih, 1.2 if ftype != "desk" else 1.6)
        f = {"id": g.uid(ftype), "type": ftype, "pose": [round((rx0 + rx1) / 2, 4), round((ry0 + ry1) / 2, 4), 0.0],
             "size": [round(sx, 3), round(sy, 3), 0.75 if ftype != "lab_bench" else 0.9], "material": "wood"}
        g.d["furniture"].append(f)
        flat.append(f["id"])
    return flat


def _decorate(g: _Gen, rec: dict, panel: str) -> None:
    """Posters, pictures, whiteboards and a coloured panel on each inner face of a room."""
    walls = {w["id"]: w for w in g.d["walls"]}
    x0, y0, x1, y1 = rec["rect"]
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    for w in walls.values():
        (ax, ay), (bx, by) = w["start"], w["end"]
        L = math.hypot(bx - ax, by - ay)
        dx, dy = (bx - ax) / L, (by - ay) / L
        # the part of this wall that bounds the room
        horizontal = abs(dy) < 1e-9
        if horizontal and not (abs(ay - y0) < 1e-6 or abs(ay - y1) < 1e-6):
            continue
        if not horizontal and not (abs(ax - x0) < 1e-6 or abs(ax - x1) < 1e-6):
            continue
        lo_w, hi_w = (x0, x1) if horizontal else (y0, y1)
        coords = (ax, bx) if horizontal else (ay, by)
        s_lo = (lo_w - coords[0]) * (dx if horizontal else dy)
        s_hi = (hi_w - coords[0]) * (dx if horizontal else dy)
        s0, s1 = max(0.0, min(s_lo, s_hi)) + 0.4, min(L, max(s_lo, s_hi)) - 0.4
        if s1 - s0 < 1.0:
            continue
        side = "left" if (-(dy) * (cx - ax) + dx * (cy - ay)) > 0 else "right"
        gaps = []
        for d in g.d["doors"]:
            if d["wall"] == w["id"]:
                s = (d["center"][0] - ax) * dx + (d["center"][1] - ay) * dy
                gaps.append((s - d["width"] / 2 - 0.1, s + d["width"] / 2 + 0.1))
        s = s0 + float(g.rng.uniform(0.3, 1.5))
        while s < s1:
            kind = str(g.rng.choice(["poster", "poster", "picture", "whiteboard", "panel", "sign", "clock"]))
            wd, ht, z = {"poster": (0.6, 0.85, 1.7), "picture": (1.0, 0.7, 1.7), "whiteboard": (1.6, 0.9, 1.8),
                         "panel": (2.0, 0.45, 2.05), "sign": (0.6, 0.3, 2.05), "clock": (0.35, 0.35, 2.1)}[kind]
            if s - wd / 2 >= s0 - 0.3 and s + wd / 2 <= s1 + 0.3 and not any(s - wd / 2 < b and s + wd / 2 > a for a, b in gaps):
                dec = {"kind": kind, "position": round(s, 3), "side": side, "width": wd, "height": ht, "z": z,
                       "seed": int(g.seed * 1000 + len(walls) + g.n)}
                g.n += 1
                if kind == "panel":
                    dec["material"] = panel
                w["decorations"].append(dec)
                s += wd / 2 + float(g.rng.uniform(1.2, 3.0))
            else:
                s += 0.4


def generate_floorplan(seed: int, config: FloorGenConfig | None = None, *, validate: bool = True,
                       validation: ValidationConfig | None = None) -> FloorPlan:
    """A random office floor; every room is reachable and the ``tour`` loop visits all."""
    cfg = config or FloorGenConfig()
    g = _Gen(int(seed), cfg)
    rng = g.rng
    t = cfg.wall_thickness
    g.materials()

    cw = g.u(*cfg.corridor_width)
    ds = g.u(*cfg.room_depth)
    dn = g.u(*cfg.room_depth)
    n_side = int(rng.integers(cfg.rooms_per_side[0], cfg.rooms_per_side[1] + 1))
    width = sum(g.u(*cfg.room_width) for _ in range(n_side))
    south = g.split(width, *cfg.room_width)
    north = g.split(width, *cfg.room_width)
    y_cs, y_cn = ds, ds + cw
    height = y_cn + dn
    yc = (y_cs + y_cn) / 2
    east = rng.random() < cfg.east_corridor_probability
    de = g.u(*cfg.room_depth) if east else 0.0
    xv0, xv1 = width, width + cw
    total_w = xv1 + de if east else width
    east_rooms = g.split(height, *cfg.room_width) if east else []
    xv = (xv0 + xv1) / 2

    paint = lambda: f"paint_{int(rng.integers(len(_PAINTS)))}"  # noqa: E731
    g.wall("ext_s", (0, 0), (total_w, 0), paint())
    g.wall("ext_n", (0, height), (total_w, height), paint())
    g.wall("ext_w", (0, 0), (0, height), paint())
    g.wall("ext_e", (total_w, 0), (total_w, height), paint())
    g.wall("corr_s", (0, y_cs), (width, y_cs), "paint_0")
    g.wall("corr_n", (0, y_cn), (width, y_cn), "paint_0")
    g.room("corridor", "corridor", 0, y_cs, width, y_cn, None)
    if east:
        g.wall("vcorr_w_s", (xv0, 0), (xv0, y_cs), "paint_0")
        g.wall("vcorr_w_n", (xv0, y_cn), (xv0, height), "paint_0")
        g.wall("vcorr_e", (xv1, 0), (xv1, height), "paint_0")
        g.room("corridor_east", "corridor", xv0, 0, xv1, height, None)

    have_kitchen = False
    counter = {"n": 0}

    def new_room(x0, y0, x1, y1, face):
        nonlocal have_kitchen
        kind = _kind(rng, have_kitchen)
        have_kitchen |= kind == "kitchen"
        counter["n"] += 1
        return g.room(f"room_{counter['n']}", kind, x0, y0, x1, y1, face)

    strips = []  # (records, partition wall prefix)
    x = 0.0
    recs_s = []
    for i, w in enumerate(south):
        recs_s.append(new_room(x, 0, x + w, y_cs, "N"))
        x += w
        if i < len(south) - 1:
            g.wall(f"part_s_{i}", (x, 0), (x, y_cs), paint())
    x = 0.0
    recs_n = []
    for i, w in enumerate(north):
        recs_n.append(new_room(x, y_cn, x + w, height, "S"))
        x += w
        if i < len(north) - 1:
            g.wall(f"part_n_{i}", (x, y_cn), (x, height), paint())
    y = 0.0
    recs_e = []
    for i, h in enumerate(east_rooms):
        recs_e.append(new_room(xv1, y, total_w, y + h, "W"))
        y += h
        if i < len(east_rooms) - 1:
            g.wall(f"part_e_{i}", (xv1, y), (total_w, y), paint())
    strips = [(recs_s, "part_s", "x"), (recs_n, "part_n", "x"), (recs_e, "part_e", "y")]

    # corridor doors: each room's door lies on its ring's span so the route goes straight in
    def door_width(kind: str) -> float:
        return g.u(1.4, 1.8) if kind in ("open_plan", "cubicles", "lab") else g.u(1.0, 1.2)

    corridor_wall = {"N": "corr_s", "S": "corr_n", "W": "vcorr_e"}
    for rec in recs_s + recs_n + recs_e:
        rx0, ry0, rx1, ry1 = g.ring(rec)
        wdt = door_width(rec["kind"])
        face = rec["door_face"]
        x0, y0, x1, y1 = rec["rect"]
        if face in ("N", "S"):
            lo, hi = max(rx0, x0 + t / 2 + wdt / 2 + 0.1), min(rx1, x1 - t / 2 - wdt / 2 - 0.1)
            cx = g.u(lo, hi) if hi > lo else (x0 + x1) / 2
            center = (cx, y1 if face == "N" else y0)
        else:
            lo, hi = max(ry0, y0 + t / 2 + wdt / 2 + 0.1), min(ry1, y1 - t / 2 - wdt / 2 - 0.1)
            cy = g.u(lo, hi) if hi > lo else (y0 + y1) / 2
            center = (x0, cy)
        d = g.door(corridor_wall[face], center, wdt)
        rec["doors"].append(d)
        rec["main_door"] = d

    # some neighbours share a door; some of those open and close on a schedule
    for recs, prefix, axis in strips:
        for i in range(len(recs) - 1):
            if rng.random() >= cfg.interior_door_probability:
                continue
            a, b = recs[i], recs[i + 1]
            if axis == "x":
                xw = a["rect"][2]
                y0, y1 = a["rect"][1], a["rect"][3]
                center = (xw, g.u(y0 + 1.0, y1 - 1.0))
            else:
                yw = a["rect"][3]
                x0, x1 = a["rect"][0], a["rect"][2]
                center = (g.u(x0 + 1.0, x1 - 1.0), yw)
            sched: tuple[float, ...] = ()
            open_ = True
            if rng.random() < 0.6:
                open_ = bool(rng.random() < 0.5)
                sched = tuple(np.cumsum(rng.uniform(60, 300, 12)))
            d = g.door(f"{prefix}_{i}", center, g.u(0.9, 1.1), open_, sched)
            a["doors"].append(d)
            b["doors"].append(d)

    # furniture, decorations, lights, places
    flat: list[str] = []
    for rec in g.rooms:
        flat += _furnish(g, rec)
        _decorate(g, rec, f"panel_{int(rng.integers(len(_PANELS)))}")
    for r in g.d["rooms"]:
        (x0, y0), _, (x1, y1), _ = r["polygon"]
        nx_, ny_ = max(1, round((x1 - x0) / 3.5)), max(1, round((y1 - y0) / 3.5))
        for i in range(nx_):
            for j in range(ny_):
                g.d["lights"].append({"id": g.uid("light"), "position": [round(x0 + (i + 0.5) * (x1 - x0) / nx_, 3),
                                                                          round(y0 + (j + 0.5) * (y1 - y0) / ny_, 3)],
                                      "intensity": 0.5})

    # the tour: corridor point -> door -> ring loop -> door -> corridor point, room after room
    def visit(rec: dict) -> list[tuple[float, float]]:
        d = rec["main_door"]
        cx, cy = d["center"]
        rx0, ry0, rx1, ry1 = g.ring(rec)
        face = rec["door_face"]
        if face in ("N", "S"):
            corridor_pt = (cx, yc)
            near_y, far_y = (ry1, ry0) if face == "N" else (ry0, ry1)
            entry = (cx, near_y)
            corners = [(rx1, near_y), (rx1, far_y), (rx0, far_y), (rx0, near_y)]
        else:
            corridor_pt = (xv, cy)
            entry = (rx0, cy)
            corners = [(rx0, ry0), (rx1, ry0), (rx1, ry1), (rx0, ry1)]
        if rng.random() < 0.5:
            corners = corners[::-1]
        loop = [entry] + corners + [entry]
        pts: list[tuple[float, float]] = [corridor_pt]
        for p in loop:
            if math.hypot(p[0] - pts[-1][0], p[1] - pts[-1][1]) > 0.05:
                pts.append(p)
        pts.append(corridor_pt)
        rec["far_point"] = ((corners[1][0] + corners[2][0]) / 2, (corners[1][1] + corners[2][1]) / 2)
        return pts

    order = sorted(recs_s, key=lambda r: r["main_door"]["center"][0])
    tour: list[tuple[float, float]] = []
    for rec in order:
        tour += visit(rec)
    if east:
        tour.append((xv, yc))
        below = sorted([r for r in recs_e if r["main_door"]["center"][1] < yc], key=lambda r: -r["main_door"]["center"][1])
        above = sorted([r for r in recs_e if r["main_door"]["center"][1] >= yc], key=lambda r: r["main_door"]["center"][1])
        for rec in below + above:
            tour += visit(rec)
        tour.append((xv, yc))
    for rec in sorted(recs_n, key=lambda r: -r["main_door"]["center"][0]):
        tour += visit(rec)
    cleaned: list[tuple[float, float]] = []
    for p in tour:
        p = (round(p[0], 4), round(p[1], 4))
        if not cleaned or math.hypot(p[0] - cleaned[-1][0], p[1] - cleaned[-1][1]) > 0.05:
            cleaned.append(p)
    if math.hypot(cleaned[0][0] - cleaned[-1][0], cleaned[0][1] - cleaned[-1][1]) <= 0.05:
        cleaned.pop()
    g.d["routes"].append({"name": "tour", "waypoints": [list(p) for p in cleaned], "loop": True,
                          "description": "every room: corridor, door, a loop inside, back out"})

    # places: a delivery spot on the far side of rooms' rings, a charger at the corridor's west end
    picks = list(rng.permutation(len(g.rooms)))
    n_del = min(cfg.delivery_places, len(g.rooms))
    for k, i in enumerate(picks):
        rec = g.rooms[i]
        fx, fy = rec["far_point"]
        g.d["places"].append({"name": f"{rec['name']}_spot", "pose": [round(fx, 4), round(fy, 4), 0.0],
                              "kind": "delivery" if k < n_del else "other"})
    extra = cfg.delivery_places - n_del
    for k in range(extra):  # more deliveries than rooms: second spots at ring corners
        rec = g.rooms[k % len(g.rooms)]
        rx0, ry0, rx1, ry1 = g.ring(rec)
        corner = [(rx0, ry0), (rx1, ry0), (rx1, ry1), (rx0, ry1)][(k // len(g.rooms)) % 4]
        g.d["places"].append({"name": f"{rec['name']}_spot_{k + 2}", "pose": [round(corner[0], 4), round(corner[1], 4), 0.0],
                              "kind": "delivery"})
    if cfg.charger:
        g.d["places"].append({"name": "charger", "pose": [round(t / 2 + 0.75, 4), round(yc, 4), math.pi], "kind": "charger"})

    # objects on flat-topped furniture; people walking the corridor
    if flat and cfg.objects:
        chosen = rng.choice(len(flat), size=min(cfg.objects, len(flat), len(OBJECT_NAMES)), replace=False)
        for name, k in zip(OBJECT_NAMES, chosen):
            g.d["objects"].append({"name": name, "furniture": flat[int(k)], "offset": [0.0, 0.0], "yaw": 0.0})
    for k in range(cfg.people):
        lane = yc + (cw / 2 - 0.5) * (1 if k % 2 else -1)
        g.d["people"].append({"id": f"person_{k + 1}", "path": [[1.5, round(lane, 3)], [round(width - 1.5, 3), round(lane, 3)]],
                              "speed": round(g.u(0.7, 1.2), 3), "loop": False, "start_time": round(g.u(0, 30), 2)})

    plan = parse_floorplan(g.d, file=f"<generated seed={seed}>")
    if validate:
        validate_floorplan(plan, validation)
    return plan


__all__ = ["FloorGenConfig", "generate_floorplan", "ROOM_KIND_WEIGHTS"]
