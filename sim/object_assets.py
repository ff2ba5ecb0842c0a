"""Deterministic generator of the searchable objects under ``assets/objects/``.

The paper's objects (rice package, book, cup, zip-disk box, soda can) at real sizes plus
distractors that share their colours, each a textured mesh: an OBJ (positions, UVs,
triangles; origin at the centre of the base, +z up, front face towards -y) and a PNG label
texture (an atlas: for boxes the side strip front|right|back|left above top|bottom, for
cylinders the wrapped side above the two caps). Labels are drawn from a seed, so each
object is recognisable at close range. ``objects.json`` lists them.

Run ``python -m sim.object_assets`` to (re)write the shipped files; the generated files are
committed, and a test regenerates them into a temporary folder and compares bytes.
Geometry is built and checked with trimesh; OBJ text is written here so that it is
byte-stable. OBJ texture coordinates follow the usual convention (v = 0 at the bottom row
of the image).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import trimesh

from ratslam.atomic import write_bytes_atomic
from sim.errors import SimError

SEED = 2024
PX_PER_M = 2000.0  # texture resolution: 0.5 mm per pixel
CYLINDER_SEGMENTS = 48
CATALOGUE = "objects.json"


@dataclass(frozen=True)
class ObjectSpec:
    """One object: shape, size (x, y, z) in metres, colours (RGB 0-255), label words."""

    name: str
    shape: str  # "box" | "cylinder" (size = (2r, 2r, h))
    size: tuple[float, float, float]
    rfch_class: str  # "small" | "large" (paper: T = 0.2 / 0.25)
    role: str  # "target" | "distractor"
    base: tuple[int, int, int]
    accent: tuple[int, int, int]
    ink: tuple[int, int, int]
    words: tuple[str, ...]
    mass_kg: float
    detail: bool = False  # extra high-contrast glyph rows: sparse labels give SIFT too few features


OBJECTS: tuple[ObjectSpec, ...] = (
    ObjectSpec("rice", "box", (0.14, 0.07, 0.22), "large", "target", (236, 196, 48), (196, 32, 32), (40, 24, 16), ("RICE", "BASMATI", "1 kg"), 1.0),
    ObjectSpec("book", "box", (0.17, 0.035, 0.24), "large", "target", (34, 56, 128), (232, 232, 224), (236, 200, 64), ("ROBOT", "VISION", "MAPS"), 0.6),
    ObjectSpec("cup", "cylinder", (0.08, 0.08, 0.095), "small", "target", (232, 232, 228), (200, 44, 44), (30, 60, 150), ("CAFE", "UNO"), 0.25, True),
    ObjectSpec("zip_disks", "box", (0.105, 0.045, 0.10), "small", "target", (40, 92, 200), (160, 160, 168), (250, 250, 250), ("ZIP", "100MB", "x10"), 0.2),
    ObjectSpec("soda_can", "cylinder", (0.066, 0.066, 0.122), "small", "target", (204, 24, 34), (245, 245, 245), (20, 20, 20), ("FIZZ", "COLA"), 0.35, True),
    ObjectSpec("cereal_box", "box", (0.19, 0.07, 0.27), "large", "distractor", (236, 196, 48), (196, 32, 32), (250, 250, 250), ("OATS", "CRUNCH"), 0.5),
    ObjectSpec("mug", "cylinder", (0.085, 0.085, 0.10), "small", "distractor", (232, 232, 228), (200, 44, 44), (200, 44, 44), ("MUG",), 0.3),
    ObjectSpec("tin", "cylinder", (0.07, 0.07, 0.11), "small", "distractor", (204, 24, 34), (245, 245, 245), (245, 245, 245), ("TEA", "TIN"), 0.3),
)

_FONTS = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_TRIPLEX, cv2.FONT_HERSHEY_COMPLEX)


def _put_text_fit(img: np.ndarray, text: str, box: tuple[int, int, int, int], colour, font: int) -> None:
    """Draw ``text`` as large as fits in box (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = box
    bw, bh = max(x1 - x0, 1), max(y1 - y0, 1)
    (tw, th), base = cv2.getTextSize(text, font, 1.0, 2)
    scale = min(bw / max(tw, 1), bh / max(th + base, 1)) * 0.9
    thick = max(1, int(round(scale * 2)))
    (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    org = (x0 + (bw - tw) // 2, y0 + (bh + th) // 2)
    cv2.putText(img, text, org, font, scale, colour, thick, cv2.LINE_AA)


def _glyph_rows(img: np.ndarray, y0: int, y1: int, colour, rng: np.random.Generator) -> None:
    """Rows of random blocky 4x5-cell glyphs (text-like, high contrast) between rows y0 and y1."""
    h, w = img.shape[:2]
    cell = max(4, h // 45)
    gw, gh = 4 * cell, 5 * cell
    y = y0
    while y + gh <= y1:
        x = int(rng.integers(cell, 3 * cell))
        while x + gw <= w - cell:
            bits = rng.random((5, 4)) < 0.5
            bits[rng.integers(5), rng.integers(4)] = True
            block = np.kron(bits, np.ones((cell, cell), bool))
            img[y : y + gh, x : x + gw][block] = colour
            x += gw + cell * (3 if rng.random() < 0.2 else 1)  # word gaps
        y += gh + cell


def _label_panel(w: int, h: int, spec: ObjectSpec, rng: np.random.Generator, main: bool,
                 detail_rng: np.random.Generator | None = None) -> np.ndarray:
    """One face's artwork (RGB): base colour, accent band, words, shapes, a barcode.

    With ``detail_rng`` (objects whose ``detail`` is set) glyph rows fill the top strip and
    the bottom of the face; a separate generator keeps every other object's label unchanged.
    """
    img = np.empty((h, w, 3), np.uint8)
    img[:] = spec.base
    font = _FONTS[int(rng.integers(len(_FONTS)))]
    band_y = int(h * rng.uniform(0.15, 0.35))
    band_h = max(2, int(h * rng.uniform(0.18, 0.28)))
    if detail_rng is not None:
        _glyph_rows(img, int(0.03 * h), band_y - 2, spec.ink, detail_rng)
        _glyph_rows(img, int(0.70 * h) if main else int(0.55 * h), int(0.97 * h) if main else int(0.76 * h), spec.ink, detail_rng)
    cv2.rectangle(img, (0, band_y), (w, band_y + band_h), spec.accent, -1)
    words = list(spec.words)
    _put_text_fit(img, words[0], (int(0.06 * w), band_y, int(0.94 * w), band_y + band_h), spec.ink if main else spec.base, font)
    for i, word in enumerate(words[1:] if main else words[::-1]):
        y0 = band_y + band_h + int(h * (0.05 + 0.14 * i))
        if y0 + int(0.12 * h) >= h:
            break
        _put_text_fit(img, word, (int(0.1 * w), y0, int(0.9 * w), y0 + int(0.12 * h)), spec.ink, font)
    for _ in range(int(rng.integers(3, 7))):  # seeded shapes make every label distinct
        colour = tuple(int(c) for c in (spec.accent if rng.random() < 0.5 else spec.ink))
        cx, cy = int(rng.uniform(0.1, 0.9) * w), int(rng.uniform(0.05, 0.95) * h)
        r = max(2, int(rng.uniform(0.03, 0.09) * min(w, h) * 2))
        kind = int(rng.integers(3))
        if kind == 0:
            cv2.circle(img, (cx, cy), r, colour, -1, cv2.LINE_AA)
        elif kind == 1:
            cv2.rectangle(img, (cx - r, cy - r // 2), (cx + r, cy + r // 2), colour, max(1, r // 4))
        else:
            pts = np.array([[cx, cy - r], [cx + r, cy + r], [cx - r, cy + r]], np.int32)
            cv2.fillConvexPoly(img, pts, colour, cv2.LINE_AA)
    if not main:  # a barcode on the side faces
        x = int(0.15 * w)
        y0, y1 = int(0.78 * h), int(0.92 * h)
        while x < 0.85 * w:
            bar = int(rng.integers(1, 4)) * max(1, w // 120)
            cv2.rectangle(img, (x, y0), (x + bar - 1, y1), (20, 20, 20), -1)
            x += bar + int(rng.integers(1, 4)) * max(1, w // 120)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), spec.accent, max(1, min(w, h) // 60))
    return img


def _px(m: float) -> int:
    return max(8, int(round(m * PX_PER_M)))


def box_texture(spec: ObjectSpec, rng: np.random.Generator) -> np.ndarray:
    """Atlas: row 0 = front | right | back | left (height z); row 1 = top | bottom (height y)."""
    sx, sy, sz = spec.size
    widths = [_px(sx), _px(sy), _px(sx), _px(sy)]
    hz, hy = _px(sz), _px(sy)
    atlas = np.zeros((hz + hy, sum(widths), 3), np.uint8)
    x = 0
    for i, w in enumerate(widths):
        atlas[:hz, x : x + w] = _label_panel(w, hz, spec, rng, main=(i % 2 == 0))
        x += w
    atlas[hz:, : widths[0]] = _label_panel(widths[0], hy, spec, rng, main=False)
    atlas[hz:, widths[0] : 2 * widths[0]] = _label_panel(widths[0], hy, spec, rng, main=False)
    return atlas


def cylinder_texture(spec: ObjectSpec, rng: np.random.Generator) -> np.ndarray:
    """Atlas: the side wrapped once around (width 2 pi r) above the top and bottom caps."""
    r, _, h = spec.size[0] / 2, spec.size[1] / 2, spec.size[2]
    wrap, hz, cap = _px(2 * math.pi * r), _px(h), _px(2 * r)
    atlas = np.zeros((hz + cap, max(wrap, 2 * cap), 3), np.uint8)
    half = wrap // 2
    detail_rng = np.random.default_rng([SEED, len(spec.name), 7]) if spec.detail else None
    atlas[:hz, :half] = _label_panel(half, hz, spec, rng, main=True, detail_rng=detail_rng)
    atlas[:hz, half:wrap] = _label_panel(wrap - half, hz, spec, rng, main=False, detail_rng=detail_rng)
    for k in range(2):
        disc = np.empty((cap, cap, 3), np.uint8)
        disc[:] = spec.accent if k == 0 else spec.base
        cv2.circle(disc, (cap // 2, cap // 2), cap // 3, spec.base if k == 0 else spec.accent, max(1, cap // 20), cv2.LINE_AA)
        atlas[hz:, k * cap : (k + 1) * cap] = disc
    return atlas


def box_mesh(size: tuple[float, float, float], tex_shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, triangles and UVs of a box on the z = 0 plane, four vertices per face."""
    sx, sy, sz = size
    widths = [_px(sx), _px(sy), _px(sx), _px(sy)]
    hz, hy = _px(sz), _px(sy)
    th, tw = tex_shape
    x0, x1, y0, y1 = -sx / 2, sx / 2, -sy / 2, sy / 2

    def uv(px, py):  # atlas pixel corner -> OBJ uv (v up)
        return (px / tw, 1.0 - py / th)

    # side faces seen from outside, counter-clockwise: lower-left, lower-right, upper-right, upper-left
    sides = [
        [(x0, y0), (x1, y0)],  # front (-y)
        [(x1, y0), (x1, y1)],  # right (+x)
        [(x1, y1), (x0, y1)],  # back (+y)
        [(x0, y1), (x0, y0)],  # left (-x)
    ]
    verts, uvs, faces = [], [], []
    u = 0
    for (a, b), w in zip(sides, widths):
        base = len(verts)
        verts += [(a[0], a[1], 0.0), (b[0], b[1], 0.0), (b[0], b[1], sz), (a[0], a[1], sz)]
        uvs += [uv(u, hz), uv(u + w, hz), uv(u + w, 0), uv(u, 0)]
        faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
        u += w
    w0 = widths[0]
    base = len(verts)  # top (+z): image up = +y
    verts += [(x0, y0, sz), (x1, y0, sz), (x1, y1, sz), (x0, y1, sz)]
    uvs += [uv(0, hz + hy), uv(w0, hz + hy), uv(w0, hz), uv(0, hz)]
    faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    base = len(verts)  # bottom (-z), wound to face down
    verts += [(x0, y1, 0.0), (x1, y1, 0.0), (x1, y0, 0.0), (x0, y0, 0.0)]
    uvs += [uv(w0, hz), uv(2 * w0, hz), uv(2 * w0, hz + hy), uv(w0, hz + hy)]
    faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(verts), np.array(faces, np.int64), np.array(uvs)


def cylinder_mesh(radius: float, height: float, tex_shape: tuple[int, int], segments: int = CYLINDER_SEGMENTS):
    """Vertices, triangles and UVs of a closed cylinder on z = 0, texture seam at -y."""
    th, tw = tex_shape
    wrap, hz, cap = _px(2 * math.pi * radius), _px(height), _px(2 * radius)
    verts, uvs, faces = [], [], []
    angles = -math.pi / 2 + 2 * math.pi * np.arange(segments + 1) / segments  # start at -y (front)
    for i, a in enumerate(angles):
        x, y = radius * math.cos(a), radius * math.sin(a)
        verts += [(x, y, 0.0), (x, y, height)]
        u = i / segments * wrap / tw
        uvs += [(u, 1.0 - hz / th), (u, 1.0)]
    for i in range(segments):
        a, b, c, d = 2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1
        faces += [(a, b, c), (a, c, d)]
    for k, z in enumerate((height, 0.0)):
        centre = len(verts)
        cu, cv = (k * cap + cap / 2) / tw, 1.0 - (hz + cap / 2) / th
        verts.append((0.0, 0.0, z))
        uvs.append((cu, cv))
        ring = len(verts)
        for a in angles[:-1]:
            verts.append((radius * math.cos(a), radius * math.sin(a), z))
            uvs.append((cu + 0.5 * cap / tw * math.cos(a), cv + 0.5 * cap / th * math.sin(a)))
        for i in range(segments):
            j = (i + 1) % segments
            faces.append((centre, ring + i, ring + j) if k == 0 else (centre, ring + j, ring + i))
    return np.array(verts), np.array(faces, np.int64), np.array(uvs)


def obj_text(name: str, vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray) -> str:
    """Wavefront OBJ with one texture coordinate per vertex (``f v/vt``), fixed precision."""
    lines = [f"# ratsim object '{name}' generated by sim/object_assets.py (seed {SEED})", f"o {name}"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in uvs]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


def build_object(spec: ObjectSpec, index: int, seed: int = SEED) -> tuple[str, np.ndarray, trimesh.Trimesh]:
    """(OBJ text, RGB texture, trimesh mesh) of one object."""
    rng = np.random.default_rng([seed, index])
    if spec.shape == "box":
        texture = box_texture(spec, rng)
        v, f, uv = box_mesh(spec.size, texture.shape[:2])
    elif spec.shape == "cylinder":
        texture = cylinder_texture(spec, rng)
        v, f, uv = cylinder_mesh(spec.size[0] / 2, spec.size[2], texture.shape[:2])
    else:
        raise SimError("unknown shape", field=f"objects[{spec.name}].shape", value=spec.shape)
    mesh = trimesh.Trimesh(vertices=v, faces=f, process=False)
    extents = mesh.bounds[1] - mesh.bounds[0]
    if not np.allclose(extents, spec.size, atol=1e-3 + 0.002 * max(spec.size)):
        raise SimError("mesh extents differ from the size", field=f"objects[{spec.name}].size", value=extents.tolist())
    return obj_text(spec.name, v, f, uv), texture, mesh


def generate(out_dir: str | os.PathLike, seed: int = SEED) -> list[Path]:
    """Write every object's OBJ and PNG and ``objects.json`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written, entries = [], []
    for i, spec in enumerate(OBJECTS):
        text, texture, mesh = build_object(spec, i, seed)
        ok, png = cv2.imencode(".png", cv2.cvtColor(texture, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        if not ok:
            raise SimError("PNG encoding failed", field=f"objects[{spec.name}].texture")
        for fname, data in ((f"{spec.name}.obj", text.encode()), (f"{spec.name}.png", png.tobytes())):
            write_bytes_atomic(out / fname, data)
            written.append(out / fname)
        entries.append({
            "name": spec.name,
            "role": spec.role,
            "shape": spec.shape,
            "mesh": f"{spec.name}.obj",
            "texture": f"{spec.name}.png",
            "size_m": [round(s, 4) for s in spec.size],
            "rfch_class": spec.rfch_class,
            "rfch_threshold": 0.2 if spec.rfch_class == "small" else 0.25,
            "mass_kg": spec.mass_kg,
            "colours_rgb": [list(spec.base), list(spec.accent), list(spec.ink)],
            "front": "-y",
            "volume_m3": round(float(mesh.volume), 7),
        })
    catalogue = {
        "version": 1,
        "generator": "sim/object_assets.py",
        "seed": seed,
        "frame": "metres; origin at the centre of the base, +z up, label front towards -y; OBJ v=0 is the image's bottom row",
        "objects": entries,
    }
    write_bytes_atomic(out / CATALOGUE, (json.dumps(catalogue, indent=2) + "\n").encode())
    written.append(out / CATALOGUE)
    return written


def load_catalogue(path: str | os.PathLike | None = None) -> list[dict]:
    """The object entries of ``objects.json`` (default: the shipped one), checked."""
    if path is None:
        import assets

        path = assets.path("objects", CATALOGUE)
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SimError(f"cannot read object catalogue ({exc})", file=path) from None
    objects = data.get("objects") if isinstance(data, dict) else None
    if not isinstance(objects, list):
        raise SimError("missing list", file=path, field="objects")
    for i, entry in enumerate(objects):
        for key in ("name", "mesh", "texture", "size_m", "rfch_class"):
            if key not in entry:
                raise SimError("missing field", file=path, field=f"objects[{i}].{key}")
        if entry["rfch_class"] not in ("small", "large"):
            raise SimError("must be 'small' or 'large'", file=path, field=f"objects[{i}].rfch_class", value=entry["rfch_class"])
        size = entry["size_m"]
        if not (isinstance(size, list) and len(size) == 3 and all(isinstance(s, (int, float)) and s > 0 for s in size)):
            raise SimError("must be three positive numbers", file=path, field=f"objects[{i}].size_m", value=size)
    return objects


@dataclass(frozen=True)
class PlacementConfig:
    """Where objects may be left: on the tops of these furniture types, at any yaw.

    ``edge_margin_m``: the object's footprint stays this far inside the top's edge;
    ``spacing_m``: objects keep this far apart; ``wall_clearance_m``: and from walls;
    ``max_top_m``: supports higher than this are skipped; ``tries``: draws per object.
    """

    supports: tuple[str, ...] = ("desk", "table", "counter", "lab_bench", "shelf", "cabinet")
    edge_margin_m: float = 0.03
    spacing_m: float = 0.15
    wall_clearance_m: float = 0.05
    max_top_m: float = 2.0
    tries: int = 400


def _footprint(x: float, y: float, yaw: float, sx: float, sy: float) -> np.ndarray:
    """(4, 2) corners of a rectangle of size (sx, sy) centred at (x, y) turned by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2
    return np.column_stack([x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]])


def _inside_box(points: np.ndarray, x: float, y: float, yaw: float, hx: float, hy: float) -> np.ndarray:
    """Which points lie inside the box of half sizes (hx, hy) at (x, y), yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = points[:, 0] - x, points[:, 1] - y
    return (np.abs(c * dx + s * dy) <= hx) & (np.abs(-s * dx + c * dy) <= hy)


def _rects_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quads (4, 2)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.column_stack([-edges[:, 1], edges[:, 0]]):
            pa, pb = a @ (nx, ny), b @ (nx, ny)
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def placement_footprint(plan, placement, size_m) -> np.ndarray:
    """(4, 2) world corners of a placed object's footprint (its x, y size; cylinders as boxes)."""
    x, y, _, yaw = plan.object_pose(placement)
    return _footprint(x, y, yaw, float(size_m[0]), float(size_m[1]))


def placement_problem(plan, placement, size_m, others=(), config: PlacementConfig = PlacementConfig()) -> str | None:
    """Why an object cannot stand there (None: it can): it must stand wholly on its support's
    top, clear of walls, of any other furniture and of the ``others`` (footprints)."""
    f = plan.furniture_item(placement.furniture)
    foot = placement_footprint(plan, placement, size_m)
    m = config.edge_margin_m
    if not _inside_box(foot, f.x, f.y, f.theta, f.size[0] / 2 - m, f.size[1] / 2 - m).all():
        return f"off the top of {f.id}"
    for g in plan.furniture:
        if g.id != f.id and _rects_overlap(foot, g.corners()):
            return f"touches {g.id}"
    grown = _footprint(*foot.mean(axis=0), plan.object_pose(placement)[3], float(size_m[0]) + 2 * config.wall_clearance_m,
                       float(size_m[1]) + 2 * config.wall_clearance_m)
    for w in plan.wall_segments_with_gaps("all"):
        box = _footprint(w.center[0], w.center[1], w.yaw, 2 * w.half_size[0], 2 * w.half_size[1])
        if w.center[2] - w.half_size[2] < f.size[2] + float(size_m[2]) and _rects_overlap(grown, box):
            return f"touches wall {w.wall}"
    for other in others:
        centre = foot.mean(axis=0)
        if _rects_overlap(foot, other) or np.hypot(*(other.mean(axis=0) - centre)) < config.spacing_m:
            return "too near another object"
    return None


def place_objects(plan, names, rng: np.random.Generator, rooms=None, config: PlacementConfig = PlacementConfig(),
                  catalogue: list[dict] | None = None, room_of: dict[str, str] | None = None) -> tuple:
    """Objects left where a person would leave them: each on the top of a desk, table,
    counter or shelf (``config.supports``) of ``rooms`` (default: anywhere; ``room_of`` names
    one room for an object), at a uniform offset and any yaw, drawn from ``rng``
    (deterministic from its seed); never in furniture or walls, never on top of one another.
    Returns ``ObjectPlacement``s in ``names`` order."""
    from sim.floorplan import ObjectPlacement

    entries = {e["name"]: e for e in (catalogue if catalogue is not None else load_catalogue())}
    supports = [f for f in plan.furniture if f.type in config.supports and f.size[2] <= config.max_top_m
                and (rooms is None or plan.room_at(f.x, f.y) in rooms)]
    if not supports:
        raise SimError("no furniture to put objects on", field="placement.rooms", value=list(rooms or []))
    placed, feet = [], []
    for name in names:
        if name not in entries:
            raise SimError("unknown object", field="placement.objects", value=name)
        size = entries[name]["size_m"]
        own = supports
        if room_of and name in room_of:
            own = [f for f in supports if plan.room_at(f.x, f.y) == room_of[name]]
            if not own:
                raise SimError(f"no furniture to put {name} on in that room", field="placement.room_of",
                               value=room_of[name])
        for _ in range(config.tries):
            f = own[int(rng.integers(len(own)))]
            hx, hy = f.size[0] / 2, f.size[1] / 2
            p = ObjectPlacement(name, f.id, (float(rng.uniform(-hx, hx)), float(rng.uniform(-hy, hy))),
                                float(rng.uniform(-math.pi, math.pi)))
            if placement_problem(plan, p, size, feet, config) is None:
                placed.append(p)
                feet.append(placement_footprint(plan, p, size))
                break
        else:
            raise SimError(f"no free place found in {config.tries} tries", field="placement.objects", value=name)
    return tuple(placed)


def main() -> int:
    """Rewrite the shipped assets (``python -m sim.object_assets``; no options)."""
    import assets

    for p in generate(assets.path("objects"), SEED):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
