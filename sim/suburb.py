"""Suburbs: a road network as data (``ratsim-suburb/1``), validated, generated from a seed.

A suburb is junctions (intersections, roundabouts, dead ends, bends) joined by streets,
each street a polyline of a kind that sets its width, its speed and how it looks (main
roads, back streets, a campus boulevard, shops, rows of look-alike houses, leafy lanes).
:func:`generate_suburb` makes one from a seed: a jittered grid of blocks with streets
removed (so the loops differ in size), cul-de-sacs, roundabouts at some crossings and the
kinds laid out as a town has them. :func:`covering_route` drives every street at least once
(a Chinese-postman tour: the odd junctions paired along shortest ways, then an Euler
circuit), as the St Lucia drive of the RatSLAM paper did. The format is documented in
``assets/suburbs/FORMAT.md``; every malformed file is a :class:`SuburbError` naming the
file, the field and the value. Building the MuJoCo world from a suburb is not here yet.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from sim.errors import SimError

SUBURB_FORMAT = "ratsim-suburb/1"

# kind -> (width m, speed km/h): what a car drives there and how wide the road is drawn
STREET_KINDS: dict[str, tuple[float, float]] = {
    "main": (14.0, 60.0), "boulevard": (18.0, 50.0), "back": (7.0, 40.0),
    "shops": (12.0, 40.0), "houses": (9.0, 50.0), "lane": (6.0, 30.0),
}
JUNCTION_KINDS = ("intersection", "roundabout", "dead_end", "bend")
MIN_STREET_M = 10.0


class SuburbError(SimError):
    """A suburb file is malformed or its road network is invalid."""


@dataclass(frozen=True)
class Junction:
    id: str
    x: float
    y: float
    kind: str


@dataclass(frozen=True)
class Street:
    id: str
    a: str                       # junction at points[0]
    b: str                       # junction at points[-1]
    kind: str
    points: tuple[tuple[float, float], ...]

    @property
    def length_m(self) -> float:
        p = np.asarray(self.points, float)
        return float(np.hypot(*np.diff(p, axis=0).T).sum())

    @property
    def width_m(self) -> float:
        return STREET_KINDS[self.kind][0]

    @property
    def speed_kmh(self) -> float:
        return STREET_KINDS[self.kind][1]


@dataclass(frozen=True)
class Suburb:
    name: str
    junctions: tuple[Junction, ...]
    streets: tuple[Street, ...]
    file: str | None = None

    def junction(self, jid: str) -> Junction:
        for j in self.junctions:
            if j.id == jid:
                return j
        raise SuburbError("no junction of that name", file=self.file, field="junction", value=jid)

    @property
    def length_m(self) -> float:
        """All the streets' length (m)."""
        return float(sum(s.length_m for s in self.streets))

    def degree(self) -> dict[str, int]:
        out = {j.id: 0 for j in self.junctions}
        for s in self.streets:
            out[s.a] += 1
            out[s.b] += 1
        return out

    @property
    def inner_loops(self) -> int:
        """Independent loops of the network (streets - junctions + 1, connected)."""
        return len(self.streets) - len(self.junctions) + 1


# ---------------------------------------------------------------------------- reading

def _fail(file, field: str, value: Any, message: str):
    raise SuburbError(message, file=file, field=field, value=value)


def _finite_pair(file, field: str, v: Any) -> tuple[float, float]:
    try:
        x, y = (float(c) for c in v)
    except (TypeError, ValueError):
        _fail(file, field, v, "must be two numbers [x, y] (m)")
    if not (math.isfinite(x) and math.isfinite(y)):
        _fail(file, field, v, "must be finite")
    return x, y


def _item_id(file, where: str, item: Any, seen: set[str], shape: str) -> str:
    """The ``id`` of one list item (an object with a unique, non-empty string id)."""
    if not isinstance(item, Mapping):
        _fail(file, where, item, f"must be an object {shape}")
    iid = item.get("id")
    if not isinstance(iid, str) or not iid:
        _fail(file, f"{where}.id", iid, "must be a non-empty string")
    if iid in seen:
        _fail(file, f"{where}.id", iid, "is used twice")
    seen.add(iid)
    return iid


def suburb_from_dict(data: Mapping[str, Any], file: str | None = None) -> Suburb:
    """A validated :class:`Suburb` from its file form."""
    if not isinstance(data, Mapping):
        _fail(file, "", type(data).__name__, "a suburb file holds one JSON object")
    if data.get("format") != SUBURB_FORMAT:
        _fail(file, "format", data.get("format"), f"must be {SUBURB_FORMAT!r}")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        _fail(file, "name", name, "must be a non-empty string")
    junctions: list[Junction] = []
    seen: set[str] = set()
    raw_j = data.get("junctions")
    if not isinstance(raw_j, list) or len(raw_j) < 2:
        _fail(file, "junctions", raw_j, "must be a list of at least two junctions")
    for i, j in enumerate(raw_j):
        where = f"junctions[{i}]"
        jid = _item_id(file, where, j, seen, "{id, xy, kind}")
        x, y = _finite_pair(file, f"{where}.xy", j.get("xy"))
        kind = j.get("kind")
        if kind not in JUNCTION_KINDS:
            _fail(file, f"{where}.kind", kind, f"unknown junction kind; expected one of {', '.join(JUNCTION_KINDS)}")
        junctions.append(Junction(jid, x, y, kind))
    at = {j.id: j for j in junctions}
    streets: list[Street] = []
    raw_s = data.get("streets")
    if not isinstance(raw_s, list) or not raw_s:
        _fail(file, "streets", raw_s, "must be a non-empty list of streets")
    sid_seen: set[str] = set()
    for i, s in enumerate(raw_s):
        where = f"streets[{i}]"
        sid = _item_id(file, where, s, sid_seen, "{id, from, to, kind, points}")
        a, b = s.get("from"), s.get("to")
        for key, v in (("from", a), ("to", b)):
            if v not in at:
                _fail(file, f"{where}.{key}", v, "no junction of that id")
        if a == b:
            _fail(file, f"{where}.to", b, "a street must join two different junctions")
        kind = s.get("kind")
        if kind not in STREET_KINDS:
            _fail(file, f"{where}.kind", kind, f"unknown street kind; expected one of {', '.join(STREET_KINDS)}")
        pts_raw = s.get("points")
        if not isinstance(pts_raw, list) or len(pts_raw) < 2:
            _fail(file, f"{where}.points", pts_raw, "must be a list of at least two [x, y] points")
        pts = tuple(_finite_pair(file, f"{where}.points[{k}]", p) for k, p in enumerate(pts_raw))
        for key, end, p in (("from", at[a], pts[0]), ("to", at[b], pts[-1])):
            if math.hypot(p[0] - end.x, p[1] - end.y) > 0.5:
                _fail(file, f"{where}.points", [list(p)], f"must begin and end at its junctions ({key} {end.id} "
                      f"is at {[end.x, end.y]})")
        street = Street(sid, a, b, kind, pts)
        if street.length_m < MIN_STREET_M:
            _fail(file, f"{where}.points", round(street.length_m, 2), f"a street must be at least {MIN_STREET_M} m long")
        streets.append(street)
    suburb = Suburb(name, tuple(junctions), tuple(streets), file)
    _check_network(suburb)
    return suburb


def _check_network(s: Suburb) -> None:
    """Degrees fit the junction kinds, streets meet only at junctions, everything is connected."""
    deg = s.degree()
    need = {"dead_end": (1, 1), "bend": (2, 2), "intersection": (3, 99), "roundabout": (3, 99)}
    for i, j in enumerate(s.junctions):
        lo, hi = need[j.kind]
        if not lo <= deg[j.id] <= hi:
            _fail(s.file, f"junctions[{i}].kind", j.kind, f"junction {j.id} has {deg[j.id]} streets; this kind needs "
                  f"{lo}{' or more' if hi == 99 else ''}")
    # segments of every street; a crossing of two streets away from a shared junction is an error
    seg, owner = [], []
    for k, st in enumerate(s.streets):
        p = np.asarray(st.points, float)
        seg.append(np.hstack([p[:-1], p[1:]]))
        owner += [k] * (len(p) - 1)
    seg = np.vstack(seg)
    owner = np.asarray(owner)
    p, r = seg[:, :2], seg[:, 2:] - seg[:, :2]
    q, sv = p[None, :, :], r[None, :, :]
    denom = r[:, None, 0] * sv[..., 1] - r[:, None, 1] * sv[..., 0]
    w = q - p[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * sv[..., 1] - w[..., 1] * sv[..., 0]) / denom
        u = (w[..., 0] * r[:, None, 1] - w[..., 1] * r[:, None, 0]) / denom
    eps = 1e-6
    cross = (np.abs(denom) > 1e-12) & (t > eps) & (t < 1 - eps) & (u > eps) & (u < 1 - eps)
    cross &= owner[:, None] != owner[None, :]
    if cross.any():
        i, j = np.argwhere(cross)[0]
        a, b = s.streets[owner[i]], s.streets[owner[j]]
        _fail(s.file, "streets", [a.id, b.id], "these streets cross where no junction joins them")
    from scipy.sparse.csgraph import connected_components

    n, _ = connected_components(_adjacency(s), directed=False)
    if n > 1:
        _fail(s.file, "streets", n, "the road network falls apart into this many pieces; every street must be reachable")


def _adjacency(s: Suburb):
    from scipy.sparse import csr_matrix

    idx = {j.id: k for k, j in enumerate(s.junctions)}
    a = np.array([idx[st.a] for st in s.streets])
    b = np.array([idx[st.b] for st in s.streets])
    w = np.array([st.length_m for st in s.streets])
    n = len(s.junctions)
    return csr_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(n, n))


def suburb_to_dict(s: Suburb) -> dict[str, Any]:
    return {"format": SUBURB_FORMAT, "name": s.name,
            "junctions": [{"id": j.id, "xy": [round(j.x, 3), round(j.y, 3)], "kind": j.kind} for j in s.junctions],
            "streets": [{"id": st.id, "from": st.a, "to": st.b, "kind": st.kind,
                         "points": [[round(x, 3), round(y, 3)] for x, y in st.points]} for st in s.streets]}


def builtin_suburbs() -> dict[str, Path]:
    import assets

    folder = assets.path("suburbs")
    return {p.stem: p for p in sorted(Path(folder).glob("*.json"))}


def load_suburb(name_or_path: str | os.PathLike) -> Suburb:
    """A built-in suburb by name, or a ``ratsim-suburb/1`` file, validated."""
    builtins = builtin_suburbs()
    path = builtins.get(str(name_or_path)) or Path(name_or_path)
    if not path.is_file():
        raise SuburbError(f"unknown suburb (built-in: {', '.join(builtins) or 'none'})", value=str(name_or_path))
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise SuburbError(f"not valid JSON (line {e.lineno}: {e.msg})", file=str(path)) from None
    return suburb_from_dict(data, str(path))


def save_suburb(s: Suburb, path: str | os.PathLike) -> Path:
    """Write ``s`` as JSON atomically (a temporary file renamed into place)."""
    from ratslam.atomic import write_text_atomic

    return write_text_atomic(Path(path), json.dumps(suburb_to_dict(s), indent=1) + "\n")


# ---------------------------------------------------------------------------- generating

@dataclass(frozen=True)
class SuburbGenConfig:
    """The generated town: a cols x rows grid of blocks ``block_m`` apart, jittered; some
    streets removed; cul-de-sacs; roundabouts at some crossings; bent lanes."""

    cols: int = 9
    rows: int = 8
    block_m: float = 200.0
    jitter_m: float = 25.0
    remove_fraction: float = 0.12     # of the grid's streets, while the network stays connected
    dead_ends: int = 6                # cul-de-sacs off the grid
    dead_end_m: tuple[float, float] = (70.0, 140.0)
    roundabout_fraction: float = 0.08  # of the four-way crossings
    bend_m: float = 12.0              # lanes bow out by up to this at their middle
    shops_radius_blocks: float = 1.6  # streets whose middle is this many blocks from the centre are shops

    def __post_init__(self) -> None:
        for name in ("cols", "rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise SuburbError("must be an integer >= 2", field=f"suburb_gen.{name}", value=v)
        for name in ("block_m", "jitter_m", "bend_m", "shops_radius_blocks"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (name == "block_m" and v < 50):
                raise SuburbError("must be a finite number (block_m >= 50, others >= 0)", field=f"suburb_gen.{name}",
                                  value=v)
        if self.jitter_m > 0.2 * self.block_m or self.bend_m > 0.15 * self.block_m:
            raise SuburbError("jitter_m must stay within 0.2 and bend_m within 0.15 of block_m (streets would cross)",
                              field="suburb_gen.jitter_m", value=[self.jitter_m, self.bend_m])
        for name in ("remove_fraction", "roundabout_fraction"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not 0 <= v < 0.5:
                raise SuburbError("must be a fraction in [0, 0.5)", field=f"suburb_gen.{name}", value=v)


def generate_suburb(seed: int, config: SuburbGenConfig | None = None) -> Suburb:
    """A suburb made from ``seed`` (the same seed, the same suburb), validated."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SuburbError("must be a non-negative integer", field="seed", value=seed)
    c = config or SuburbGenConfig()
    rng = np.random.default_rng([int(seed), 26])
    cols, rows = c.cols, c.rows
    xy = {(i, k): (i * c.block_m + rng.uniform(-c.jitter_m, c.jitter_m),
                   k * c.block_m + rng.uniform(-c.jitter_m, c.jitter_m)) for i in range(cols) for k in range(rows)}
    edges = [((i, k), (i + 1, k)) for k in range(rows) for i in range(cols - 1)] + \
            [((i, k), (i, k + 1)) for i in range(cols) for k in range(rows - 1)]
    main_col, main_row, boulevard_row = cols // 2, rows // 2, max(1, rows // 4)

    def protected(e) -> bool:  # the main roads and the boulevard run the whole way
        (i0, k0), (i1, k1) = e
        return (k0 == k1 and k0 in (main_row, boulevard_row)) or (i0 == i1 == main_col)

    keep = set(edges)
    order = [edges[j] for j in rng.permutation(len(edges))]
    target = int(round(c.remove_fraction * len(edges)))
    removed = 0
    for e in order:
        if removed >= target:
            break
        if protected(e):
            continue
        trial = keep - {e}
        if _grid_connected(trial, xy):
            keep, removed = trial, removed + 1
    # cul-de-sacs: short spurs out of the grid's edge or into a block
    spurs = []
    for d in range(c.dead_ends):
        i, k = int(rng.integers(cols)), int(rng.integers(rows))
        if i in (0, cols - 1) or k in (0, rows - 1):
            angle = math.atan2((k - (rows - 1) / 2) or 0.01, (i - (cols - 1) / 2) or 0.01)
        else:
            angle = float(rng.uniform(0, 2 * math.pi))
            angle = round(angle / (math.pi / 4)) * (math.pi / 4) + math.pi / 8  # into the block, not along a street
        length = float(rng.uniform(*c.dead_end_m)) if (i in (0, cols - 1) or k in (0, rows - 1)) \
            else min(float(rng.uniform(*c.dead_end_m)), 0.35 * c.block_m)
        x0, y0 = xy[(i, k)]
        spurs.append(((i, k), (x0 + length * math.cos(angle), y0 + length * math.sin(angle)), d))
    # junction ids and kinds
    deg: dict[tuple, int] = {n: 0 for n in xy}
    for a, b in keep:
        deg[a] += 1
        deg[b] += 1
    for n, _, _ in spurs:
        deg[n] += 1
    used = [n for n in sorted(xy) if deg[n] > 0]
    jid = {n: f"j{n[0]}_{n[1]}" for n in used}
    junctions = []
    for n in used:
        d = deg[n]
        kind = "dead_end" if d == 1 else "bend" if d == 2 else "intersection"
        if d == 4 and rng.random() < c.roundabout_fraction:
            kind = "roundabout"
        junctions.append(Junction(jid[n], float(xy[n][0]), float(xy[n][1]), kind))
    centre = np.array([(cols - 1) / 2 * c.block_m, (rows - 1) / 2 * c.block_m])
    streets = []
    for a, b in sorted(keep):
        (i0, k0), (i1, k1) = a, b
        pa, pb = np.array(xy[a]), np.array(xy[b])
        mid = 0.5 * (pa + pb)
        if k0 == k1 and k0 == main_row or i0 == i1 == main_col:
            kind = "main"
        elif k0 == k1 == boulevard_row:
            kind = "boulevard"
        elif np.hypot(*(mid - centre)) < c.shops_radius_blocks * c.block_m:
            kind = "shops"
        elif min(i0, i1) == 0 or max(i0, i1) == cols - 1 or min(k0, k1) == 0 or max(k0, k1) == rows - 1:
            kind = "lane" if rng.random() < 0.6 else "houses"
        else:
            kind = "back" if rng.random() < 0.35 else "houses"
        pts = [tuple(pa)]
        if kind == "lane" and c.bend_m > 0:
            d = pb - pa
            normal = np.array([-d[1], d[0]]) / max(np.hypot(*d), 1e-9)
            pts.append(tuple(mid + normal * float(rng.uniform(-c.bend_m, c.bend_m))))
        pts.append(tuple(pb))
        streets.append(Street(f"{jid[a]}-{jid[b]}", jid[a], jid[b], kind, tuple((float(x), float(y)) for x, y in pts)))
    for n, end, d in spurs:
        eid = f"end{d}"
        junctions.append(Junction(eid, float(end[0]), float(end[1]), "dead_end"))
        streets.append(Street(f"{jid[n]}-{eid}", jid[n], eid, "houses", (tuple(map(float, xy[n])), tuple(map(float, end)))))
    return suburb_from_dict(suburb_to_dict(Suburb(f"suburb_{int(seed)}", tuple(junctions), tuple(streets))))


def _grid_connected(edges: set, nodes: Mapping) -> bool:
    """Whether ``edges`` join every grid node that has one into one piece (and none is left alone)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    idx = {n: k for k, n in enumerate(sorted(nodes))}
    a = np.array([idx[e[0]] for e in edges])
    b = np.array([idx[e[1]] for e in edges])
    m = csr_matrix((np.ones(len(a)), (a, b)), shape=(len(idx), len(idx)))
    n, labels = connected_components(m, directed=False)
    return n == 1


# ---------------------------------------------------------------------------- driving every street

def covering_route(s: Suburb, start: str | None = None) -> tuple[str, ...]:
    """Junction ids of a closed drive from ``start`` (the first junction) along every street at
    least once: odd junctions paired greedily along shortest ways (those ways driven twice),
    then an Euler circuit (Hierholzer). Consecutive ids are joined by a street."""
    from scipy.sparse.csgraph import dijkstra

    ids = [j.id for j in s.junctions]
    idx = {j: k for k, j in enumerate(ids)}
    start = ids[0] if start is None else start
    if start not in idx:
        raise SuburbError("no junction of that name", file=s.file, field="start", value=start)
    adj = _adjacency(s)
    # multigraph edges: (a, b) per street, plus the doubled shortest ways between odd junctions
    multi = [(idx[st.a], idx[st.b]) for st in s.streets]
    deg = np.zeros(len(ids), int)
    for a, b in multi:
        deg[a] += 1
        deg[b] += 1
    odd = [int(k) for k in np.flatnonzero(deg % 2)]
    if odd:
        dist, pred = dijkstra(adj, directed=False, indices=odd, return_predecessors=True)
        left = set(range(len(odd)))
        while left:
            i = min(left)
            left.remove(i)
            j = min(left, key=lambda q: (dist[i, odd[q]], q))
            left.remove(j)
            node = odd[j]
            while node != odd[i]:
                prev = int(pred[i, node])
                multi.append((prev, node))
                node = prev
    nbrs: dict[int, list[int]] = {k: [] for k in range(len(ids))}
    for e, (a, b) in enumerate(multi):
        nbrs[a].append(e)
        nbrs[b].append(e)
    used = np.zeros(len(multi), bool)
    stack, circuit = [idx[start]], []
    while stack:
        v = stack[-1]
        while nbrs[v] and used[nbrs[v][-1]]:
            nbrs[v].pop()
        if nbrs[v]:
            e = nbrs[v].pop()
            used[e] = True
            a, b = multi[e]
            stack.append(b if a == v else a)
        else:
            circuit.append(stack.pop())
    return tuple(ids[k] for k in circuit[::-1])


def route_length_m(s: Suburb, route: tuple[str, ...]) -> float:
    """Length (m) of a junction route, along the shortest street between each consecutive pair."""
    best: dict[frozenset, float] = {}
    for st in s.streets:
        key = frozenset((st.a, st.b))
        best[key] = min(best.get(key, math.inf), st.length_m)
    total = 0.0
    for a, b in zip(route, route[1:]):
        key = frozenset((a, b))
        if key not in best:
            raise SuburbError("no street joins these junctions", file=s.file, field="route", value=[a, b])
        total += best[key]
    return total
