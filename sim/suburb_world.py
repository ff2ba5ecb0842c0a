"""A suburb as a MuJoCo world and the roof camera of a car driving it, drawn at city scale.

Each street is an asphalt strip with a kerb-side row of what that kind of street has:
rows of look-alike houses with gardens and trees, shop fronts close to the road in bright
colours, big blocks along main roads, campus buildings set back behind an avenue of trees on
the boulevard, dense trees along lanes, fences along back streets, and parked cars. Colours
come from the seed. The car is a mocap body carrying the camera (its pose is the drive's
ground truth, :mod:`sim.car`): no physics is needed to look.

MuJoCo draws every geom of a scene, and a town has thousands; the renderer leaves out the
geoms outside the camera's frustum and beyond ``draw_distance_m``
(:class:`sim.rendering.MultiViewRenderer`), so a frame costs what the nearby street costs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.errors import SimError
from sim.suburb import Suburb

CITY_GROUP = 1       # streets' surroundings: culled by frustum and distance
GROUND_GROUP = 0     # the ground plane and the car's own geoms


@dataclass(frozen=True)
class RoofCameraConfig:
    """The car's one camera (grayscale by default, as the paper's)."""

    width: int = 64
    height: int = 48
    fovy_deg: float = 50.0
    height_m: float = 1.5
    pitch_deg: float = -3.0          # a little down, toward the road ahead
    grayscale: bool = True
    draw_distance_m: float = 150.0   # geoms farther than this are not drawn

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 8 <= v <= 1024:
                raise SimError("must be an integer from 8 to 1024", field=f"roof_camera.{name}", value=v)
        for name in ("fovy_deg", "height_m", "draw_distance_m"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise SimError("must be a finite number > 0", field=f"roof_camera.{name}", value=v)


@dataclass(frozen=True)
class RoadConfig:
    """How the roads look: what scanline visual odometry reads the car's speed from.

    A plain grey strip has nothing that moves as the car drives; these roads have a
    tileable asphalt texture (``tile_m`` metres a tile), dashed centre and lane lines (Australian
    urban: 3 m dash, 9 m gap), kerbs and footpaths, give-way lines before junctions and zebra
    crossings on shopping streets. Everything is placed from the seed."""

    textured: bool = True
    tile_m: float = 6.0
    dash_m: float = 3.0
    gap_m: float = 9.0
    line_width_m: float = 0.18
    kerb_width_m: float = 0.3
    kerb_height_m: float = 0.15
    footpath_m: float = 1.8
    junction_clear_m: float = 9.0     # kerbs and markings stop this far from a junction
    give_way_lines: bool = True
    zebra_crossings: bool = True

    def __post_init__(self) -> None:
        for name in ("tile_m", "dash_m", "gap_m", "line_width_m", "kerb_width_m", "kerb_height_m", "footpath_m",
                     "junction_clear_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise SimError("must be a finite number > 0", field=f"roads.{name}", value=v)
        for name in ("textured", "give_way_lines", "zebra_crossings"):
            if not isinstance(getattr(self, name), bool):
                raise SimError("must be true or false", field=f"roads.{name}", value=getattr(self, name))


ASPHALT = {"main": 0.22, "boulevard": 0.26, "back": 0.33, "shops": 0.24, "houses": 0.3, "lane": 0.36}
PAINT = [0.9, 0.9, 0.86, 1.0]


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _frontage(spec, rng, st, side: float, palette: dict, avenue_rng, detail_rng) -> None:
    """The buildings, trees, fences and parked cars along one side of one street
    (``avenue_rng``, ``detail_rng``: the boulevard's and the details' own streams, so that
    where everything stands is drawn as before)."""
    import mujoco

    box, sph = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_SPHERE
    p = np.asarray(st.points, float)
    half_road = st.width_m / 2
    kind = st.kind
    spacing = {"houses": 16.0, "shops": 9.0, "main": 26.0, "lane": 9.0, "back": 14.0}.get(kind)   # boulevard: _avenue
    for a, b in zip(p[:-1], p[1:]):
        d = b - a
        length = float(np.hypot(*d))
        if length < 1e-6:
            continue
        u = d / length
        n = side * np.array([-u[1], u[0]])
        yaw = math.atan2(u[1], u[0])
        if kind == "boulevard":
            _avenue(spec, avenue_rng, a, u, n, yaw, length, half_road, palette)
            continue
        s = 14.0  # keep the junctions clear
        while s < length - 14.0:
            c = a + s * u
            if kind == "houses":
                # look-alike houses: one of two colours, a tree in every garden; lots, houses and
                # setbacks differ a little (clones at a fixed pitch would make every house the same place)
                lot = float(rng.uniform(13.0, 20.0))
                shade = palette["house"][int(rng.integers(2))]
                w, depth, h = min(float(rng.uniform(8.5, 12.0)), lot - 2.0), 8.0, float(rng.uniform(5.0, 6.5))
                pos = c + n * (half_road + 7.0 + float(rng.uniform(-1.5, 1.5)) + depth / 2)
                _house(spec, detail_rng, pos, u, n, yaw, (w, depth, h), shade, palette)
                tree = c + n * (half_road + 3.0) + u * float(rng.uniform(-lot / 3, lot / 3))
                r = float(rng.uniform(1.8, 2.6))
                spec.worldbody.add_geom(type=sph, pos=[*tree, 1.3 + r], size=[r, 0, 0], rgba=palette["leaf"],
                                        group=CITY_GROUP, contype=0, conaffinity=0)
            elif kind == "shops":
                shade = palette["shop"][int(rng.integers(len(palette["shop"])))]
                pos = c + n * (half_road + 2.5 + 4.0)
                spec.worldbody.add_geom(type=box, pos=[*pos, 2.5], size=[spacing / 2 - 0.3, 4.0, 2.5], quat=_yaw_quat(yaw),
                                        rgba=shade, group=CITY_GROUP, contype=0, conaffinity=0)
            elif kind == "main":
                h = float(rng.uniform(8.0, 16.0))
                pos = c + n * (half_road + 4.0 + 8.0)
                spec.worldbody.add_geom(type=box, pos=[*pos, h / 2], size=[11.0, 8.0, h / 2], quat=_yaw_quat(yaw),
                                        rgba=palette["block"][int(rng.integers(3))], group=CITY_GROUP, contype=0, conaffinity=0)
            elif kind == "lane":
                tree = c + n * (half_road + float(rng.uniform(1.5, 5.0)))
                z, r = float(rng.uniform(3.0, 5.0)), float(rng.uniform(2.0, 3.5))
                # trees of three shades on trunks, now and then a bush: one shade of crowns
                # floating at one pitch looks the same all along the lane
                leaf = palette["avenue_leaf"][int(detail_rng.integers(len(palette["avenue_leaf"])))]
                _tree(spec, tree, max(z - 0.7 * r, 0.3), float(detail_rng.uniform(0.15, 0.3)), z, r, leaf, palette)
                if detail_rng.random() < 0.3:
                    bush = c + u * float(detail_rng.uniform(-4.0, 4.0)) + n * (half_road + float(detail_rng.uniform(1.0, 3.0)))
                    br = float(detail_rng.uniform(0.6, 1.4))
                    spec.worldbody.add_geom(type=sph, pos=[*bush, 0.6 * br], size=[br, 0, 0],
                                            rgba=palette["avenue_leaf"][int(detail_rng.integers(len(palette["avenue_leaf"])))],
                                            group=CITY_GROUP, contype=0, conaffinity=0)
            else:  # back streets: fences and sheds
                _back_lot(spec, detail_rng, c, u, n, yaw, spacing, half_road, palette)
            if kind in ("houses", "shops", "back") and rng.random() < 0.25:   # a parked car
                car = c + u * 5.0 + n * (half_road - 1.2)
                spec.worldbody.add_geom(type=box, pos=[*car, 0.75], size=[2.2, 0.9, 0.75], quat=_yaw_quat(yaw),
                                        rgba=palette["car"][int(rng.integers(3))], group=CITY_GROUP, contype=0, conaffinity=0)
            s += lot if kind == "houses" else spacing


def _house(spec, rng, pos, u, n, yaw: float, size, shade, palette: dict) -> None:
    """A house: walls of the street's shade give or take a little, a roof of its own tone, a
    front door and one or two windows on the side facing the street (plain boxes of two
    colours made a row of houses one blank wall, the same from any of them)."""
    import mujoco

    box = mujoco.mjtGeom.mjGEOM_BOX
    w, depth, h = size
    v = float(np.clip(shade[0] + rng.uniform(-0.07, 0.07), 0.3, 0.95))
    spec.worldbody.add_geom(type=box, pos=[*pos, h / 2], size=[w / 2, depth / 2, h / 2], quat=_yaw_quat(yaw),
                            rgba=[v, v, v, 1.0], group=CITY_GROUP, contype=0, conaffinity=0)
    roof = float(rng.uniform(0.8, 1.8))
    spec.worldbody.add_geom(type=box, pos=[*pos, h + roof / 2], size=[w / 2 + 0.4, depth / 2 + 0.4, roof / 2],
                            quat=_yaw_quat(yaw), rgba=palette["roof"][int(rng.integers(len(palette["roof"])))],
                            group=CITY_GROUP, contype=0, conaffinity=0)
    front = pos - n * (depth / 2 + 0.03)
    door = float(rng.uniform(-0.35, 0.35)) * w
    spec.worldbody.add_geom(type=box, pos=[*(front + u * door), 1.05], size=[0.5, 0.03, 1.05], quat=_yaw_quat(yaw),
                            rgba=palette["door"][int(rng.integers(len(palette["door"])))],
                            group=CITY_GROUP, contype=0, conaffinity=0)
    for _ in range(int(rng.integers(1, 3))):
        at = float(rng.uniform(-0.4, 0.4)) * w
        if abs(at - door) < 1.4:
            continue
        ww = float(rng.uniform(0.6, 1.1))
        spec.worldbody.add_geom(type=box, pos=[*(front + u * at), 1.6], size=[ww, 0.03, 0.6], quat=_yaw_quat(yaw),
                                rgba=palette["window"], group=CITY_GROUP, contype=0, conaffinity=0)


def _tree(spec, xy, trunk_m: float, trunk_radius_m: float, crown_z: float, crown_r: float, leaf, palette: dict) -> None:
    """A tree: a trunk ``trunk_m`` high and a round crown of radius ``crown_r`` centred ``crown_z`` up."""
    import mujoco

    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[*xy, trunk_m / 2], size=[trunk_radius_m, trunk_m / 2, 0],
                            rgba=palette["trunk"], group=CITY_GROUP, contype=0, conaffinity=0)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[*xy, crown_z], size=[crown_r, 0, 0], rgba=leaf,
                            group=CITY_GROUP, contype=0, conaffinity=0)


def _back_lot(spec, rng, c, u, n, yaw: float, lot: float, half_road: float, palette: dict) -> None:
    """One lot along a back street: a fence of its own height and tone (or a driveway's gap),
    now and then a shed or garage and a tree behind it. One fence of one colour all the way
    along looks the same everywhere (the built-in suburb's back streets made 36 of the 62 false
    loop closures of its full drive with it)."""
    import mujoco

    box = mujoco.mjtGeom.mjGEOM_BOX
    if rng.random() < 0.85:
        h = float(rng.uniform(0.9, 2.0))
        pos = c + n * (half_road + 1.5)
        spec.worldbody.add_geom(type=box, pos=[*pos, h / 2], size=[lot / 2 - float(rng.uniform(0.3, 2.5)), 0.05, h / 2],
                                quat=_yaw_quat(yaw), rgba=palette["fence"][int(rng.integers(len(palette["fence"])))],
                                group=CITY_GROUP, contype=0, conaffinity=0)
    if rng.random() < 0.45:
        w, h, depth = float(rng.uniform(2.5, 6.0)), float(rng.uniform(2.0, 3.5)), float(rng.uniform(2.5, 5.0))
        pos = c + u * float(rng.uniform(-lot / 4, lot / 4)) + n * (half_road + float(rng.uniform(3.0, 7.0)) + depth / 2)
        spec.worldbody.add_geom(type=box, pos=[*pos, h / 2], size=[w / 2, depth / 2, h / 2], quat=_yaw_quat(yaw),
                                rgba=palette["shed"][int(rng.integers(len(palette["shed"])))],
                                group=CITY_GROUP, contype=0, conaffinity=0)
    if rng.random() < 0.35:
        tree = c + u * float(rng.uniform(-lot / 2, lot / 2)) + n * (half_road + float(rng.uniform(4.0, 9.0)))
        r, trunk = float(rng.uniform(1.5, 3.2)), float(rng.uniform(1.5, 3.0))
        _tree(spec, tree, trunk, 0.2, trunk + 0.8 * r, r,
              palette["avenue_leaf"][int(rng.integers(len(palette["avenue_leaf"])))], palette)


def _avenue(spec, rng, a, u, n, yaw: float, length: float, half_road: float, palette: dict) -> None:
    """One side of one stretch of the campus boulevard: an avenue of trees, the campus set back
    behind it. Trees stand at uneven gaps and differ in size and shade, the buildings differ
    in length, height, depth, setback and tone with lawns between them: an avenue of clones at
    a fixed pitch looks the same every 15 m, and a camera cannot tell one stretch from the next
    (the first 10 km of the built-in suburb's drive made 84 of its 87 false loop closures on it)."""
    import mujoco

    box = mujoco.mjtGeom.mjGEOM_BOX
    s = 14.0 + float(rng.uniform(0.0, 8.0))
    while s < length - 14.0:   # trees: 8-22 m apart, now and then a gap
        if rng.random() < 0.85:
            tree = a + s * u + n * (half_road + float(rng.uniform(1.5, 3.0)))
            r = float(rng.uniform(2.0, 3.8))
            trunk = float(rng.uniform(1.8, 3.5))
            radius = float(rng.uniform(0.15, 0.35))
            _tree(spec, tree, trunk, radius, trunk + 0.8 * r, r,
                  palette["avenue_leaf"][int(rng.integers(len(palette["avenue_leaf"])))], palette)
        s += float(rng.uniform(8.0, 22.0))
    s = 14.0 + float(rng.uniform(0.0, 15.0))
    while s < length - 14.0:   # buildings 12-40 m long, 4-20 m high, lawns of 4-30 m between
        along = min(float(rng.uniform(12.0, 40.0)), length - 14.0 - s)
        if along > 6.0:
            h, depth = float(rng.uniform(4.0, 20.0)), float(rng.uniform(10.0, 22.0))
            pos = a + (s + along / 2) * u + n * (half_road + float(rng.uniform(12.0, 32.0)) + depth / 2)
            spec.worldbody.add_geom(type=box, pos=[*pos, h / 2], size=[along / 2, depth / 2, h / 2], quat=_yaw_quat(yaw),
                                    rgba=palette["campus"][int(rng.integers(len(palette["campus"])))],
                                    group=CITY_GROUP, contype=0, conaffinity=0)
        s += along + float(rng.uniform(4.0, 30.0))


def _road_materials(spec, road: RoadConfig, rng) -> dict[str, str | None]:
    """One asphalt material per street kind (None: untextured roads)."""
    import mujoco

    from sim.textures import asphalt_texture

    out: dict[str, str | None] = {}
    for kind, shade in ASPHALT.items():
        if not road.textured:
            out[kind] = None
            continue
        image = asphalt_texture(int(rng.integers(2**31)), min(1.0, shade * 1.15))
        tex = spec.add_texture(name=f"tex:asphalt:{kind}", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               width=image.shape[1], height=image.shape[0], nchannel=3)
        tex.data = np.ascontiguousarray(image).tobytes()
        mat = spec.add_material(name=f"asphalt:{kind}")
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex:asphalt:{kind}"
        mat.texuniform = True
        mat.texrepeat = [1.0 / road.tile_m, 1.0 / road.tile_m]
        mat.specular = 0.0
        mat.shininess = 0.0
        out[kind] = mat.name
    return out


def _flat(spec, centre, along: float, across: float, yaw: float, top: float, rgba, thick: float = 0.005,
          material: str | None = None) -> None:
    """A flat box on the ground: ``along`` x ``across`` metres, its top at ``top``."""
    import mujoco

    kw = {"material": material} if material else {"rgba": rgba}
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=[float(centre[0]), float(centre[1]), top - thick / 2],
                            size=[along / 2, across / 2, thick / 2], quat=_yaw_quat(yaw), group=CITY_GROUP,
                            contype=0, conaffinity=0, **kw)


def _road(spec, road: RoadConfig, st, k: int, material: str | None, rng, ends: tuple[bool, bool]) -> None:
    """One street's asphalt, kerbs, footpaths and markings. ``ends``: whether each end meets
    other streets (a give-way line before it)."""
    p = np.asarray(st.points, float)
    w = st.width_m
    top = 0.02 + 0.0015 * (k % 7)          # streets overlapping at a junction do not z-fight
    seg = np.diff(p, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    start = np.r_[0.0, np.cumsum(lengths)]
    total = float(start[-1])
    clear = min(road.junction_clear_m, 0.3 * total)
    for i, (a, d, length) in enumerate(zip(p[:-1], seg, lengths)):
        if length < 1e-6:
            continue
        u = d / length
        yaw = math.atan2(u[1], u[0])
        n = np.array([-u[1], u[0]])
        # the asphalt runs half a width past each end, filling the junction
        _flat(spec, a + d / 2, length + w, w, yaw, top, [ASPHALT[st.kind]] * 3 + [1.0], thick=0.02, material=material)
        lo = max(0.0, clear - start[i])
        hi = min(length, total - clear - start[i])
        if hi - lo < 1.0:
            continue
        mid, span = a + u * (lo + hi) / 2, hi - lo
        for side in (1.0, -1.0):   # kerb and footpath, kept clear of the junctions
            off = side * (w / 2 + road.kerb_width_m / 2)
            _flat(spec, mid + n * off, span, road.kerb_width_m, yaw, road.kerb_height_m, [0.72, 0.72, 0.7, 1.0],
                  thick=road.kerb_height_m)
            off = side * (w / 2 + road.kerb_width_m + road.footpath_m / 2)
            _flat(spec, mid + n * off, span, road.footpath_m, yaw, 0.03, [0.62, 0.61, 0.58, 1.0], thick=0.02)
    # markings along the whole centre line: dashes at a random phase, lane lines on wide roads
    offsets = [0.0] if w >= 7.0 else []
    if w >= 12.0:
        offsets += [-w / 4, w / 4]
    period = road.dash_m + road.gap_m
    if offsets:
        s0 = clear + float(rng.uniform(0.0, period))
        centres = np.arange(s0, total - clear - road.dash_m, period) + road.dash_m / 2
        for s in centres:
            i = int(np.clip(np.searchsorted(start, s, side="right") - 1, 0, len(seg) - 1))
            if lengths[i] < 1e-6:
                continue
            u = seg[i] / lengths[i]
            c = p[i] + u * (s - start[i])
            n = np.array([-u[1], u[0]])
            for off in offsets:
                _flat(spec, c + n * off, road.dash_m, road.line_width_m, math.atan2(u[1], u[0]), top + 0.002, PAINT)
    if road.give_way_lines and total > 2 * clear + 2.0:
        # across the left lane (cars keep left) just before each junction that other streets meet
        for end, (at, u_seg) in enumerate(((p[0], seg[0]), (p[-1], -seg[-1]))):
            if not ends[end]:
                continue
            u = u_seg / max(float(np.hypot(*u_seg)), 1e-9)   # pointing away from the junction
            n = np.array([-u[1], u[0]])
            c = at + u * (clear - 0.5) - n * (w / 4)          # the lane arriving at the junction
            _flat(spec, c, 0.4, w / 2 - 0.3, math.atan2(u[1], u[0]), top + 0.002, PAINT)
    if road.zebra_crossings and st.kind == "shops" and total > 40.0:
        s = total * float(rng.uniform(0.35, 0.65))
        i = int(np.clip(np.searchsorted(start, s, side="right") - 1, 0, len(seg) - 1))
        u = seg[i] / lengths[i]
        n = np.array([-u[1], u[0]])
        c = p[i] + u * (s - start[i])
        for q in np.arange(-w / 2 + 0.6, w / 2 - 0.5, 1.0):   # stripes along the road, across its width
            _flat(spec, c + n * q, 3.0, 0.5, math.atan2(u[1], u[0]), top + 0.002, PAINT)


def build_suburb_spec(suburb: Suburb, camera: RoofCameraConfig | None = None, seed: int = 0,
                      roads: RoadConfig | None = None):
    """The MjSpec of ``suburb`` with a camera car (mocap body ``car``, camera ``roof``)."""
    import mujoco

    from sim.rendering import apply_render_settings

    cam = camera or RoofCameraConfig()
    rng = np.random.default_rng([int(seed), 27])
    spec = mujoco.MjSpec()
    spec.modelname = suburb.name
    apply_render_settings(spec, cam.width, cam.height)
    spec.stat.extent = 1.0              # znear and zfar are in units of the extent: metres here
    spec.visual.map.znear = 0.1
    spec.visual.map.zfar = cam.draw_distance_m + 50.0
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.2, 0.2, 0.2]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.62, 0.72, 0.86], rgb2=[0.92, 0.93, 0.96], width=64, height=64)
    xy = np.array([[j.x, j.y] for j in suburb.junctions])
    lo, hi = xy.min(axis=0) - 200.0, xy.max(axis=0) + 200.0
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[*centre, 0.0],
                            size=[half[0], half[1], 50.0], rgba=[0.42, 0.5, 0.36, 1], group=GROUND_GROUP)
    spec.worldbody.add_light(name="sun", pos=[*centre, 500.0], dir=[0.3, 0.2, -1.0],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=False,
                             diffuse=[0.6, 0.6, 0.6], specular=[0, 0, 0])

    def tone(v):
        return [v, v, v, 1.0]
    palette = {
        "house": [tone(float(rng.uniform(0.75, 0.85))), tone(float(rng.uniform(0.55, 0.65)))],
        "shop": [[0.9, 0.3, 0.25, 1], [0.95, 0.85, 0.3, 1], [0.3, 0.5, 0.9, 1], [0.95, 0.95, 0.95, 1], [0.2, 0.2, 0.25, 1]],
        "block": [tone(0.5), tone(0.68), tone(0.35)], "leaf": [0.2, 0.42, 0.18, 1],
        "campus": [[0.78, 0.7, 0.6, 1], [0.62, 0.5, 0.42, 1], [0.88, 0.86, 0.8, 1], [0.5, 0.52, 0.55, 1]],
        "avenue_leaf": [[0.2, 0.42, 0.18, 1], [0.3, 0.5, 0.22, 1], [0.14, 0.32, 0.15, 1]],
        "trunk": [0.35, 0.25, 0.15, 1],
        "fence": [[0.55, 0.45, 0.35, 1], [0.3, 0.26, 0.22, 1], [0.75, 0.74, 0.7, 1], [0.6, 0.3, 0.22, 1]],
        "roof": [[0.45, 0.2, 0.15, 1], [0.3, 0.3, 0.33, 1], [0.6, 0.58, 0.55, 1]],
        "door": [[0.3, 0.2, 0.12, 1], [0.15, 0.15, 0.18, 1], [0.7, 0.7, 0.65, 1]], "window": [0.12, 0.14, 0.18, 1],
        "shed": [[0.8, 0.8, 0.78, 1], [0.45, 0.48, 0.5, 1], [0.62, 0.55, 0.42, 1], [0.3, 0.36, 0.3, 1]],
        "car": [[0.8, 0.1, 0.1, 1], [0.1, 0.1, 0.12, 1], [0.85, 0.85, 0.88, 1]],
    }
    road = roads or RoadConfig()
    road_rng = np.random.default_rng([int(seed), 28])   # its own stream: the frontage stays as it was
    materials = _road_materials(spec, road, road_rng)
    avenue_rng = np.random.default_rng([int(seed), 29])
    detail_rng = np.random.default_rng([int(seed), 30])   # houses' facades, the lanes' trees, the back streets' lots
    degree = suburb.degree()
    for k, st in enumerate(suburb.streets):
        _road(spec, road, st, k, materials[st.kind], road_rng, (degree[st.a] >= 3, degree[st.b] >= 3))
        for side in (1.0, -1.0):
            _frontage(spec, rng, st, side, palette, avenue_rng, detail_rng)
    car = spec.worldbody.add_body(name="car", mocap=True, pos=[float(xy[0, 0]), float(xy[0, 1]), 0.0])
    pitch = math.radians(cam.pitch_deg)
    # a MuJoCo camera looks along its -z with +y up: this one looks along the car's +x, pitched
    car.add_camera(name="roof", pos=[0.0, 0.0, cam.height_m], fovy=cam.fovy_deg,
                   xyaxes=[0.0, -1.0, 0.0, -math.sin(pitch), 0.0, math.cos(pitch)])
    return spec


class SuburbCamera:
    """A compiled suburb and its roof camera: ``image(pose)`` renders what the car sees there."""

    def __init__(self, suburb: Suburb, camera: RoofCameraConfig | None = None, seed: int = 0,
                 cull: bool = True, roads: RoadConfig | None = None) -> None:
        import mujoco  # sim/__init__ has made MUJOCO_GL egl where there is no display

        from sim.rendering import MultiViewRenderer, View

        self.config = camera or RoofCameraConfig()
        self.suburb = suburb
        self.model = build_suburb_spec(suburb, self.config, seed, roads).compile()
        self.data = mujoco.MjData(self.model)
        self._mujoco = mujoco
        self._mocap = int(self.model.body_mocapid[self.model.body("car").id])
        c = self.config
        self._view = View(self.model.camera("roof").id, 0, 0, c.width, c.height)
        self.renderer = MultiViewRenderer(self.model, c.width, c.height, cull_groups=(CITY_GROUP,) if cull else (),
                                          cull_distance_m=c.draw_distance_m if cull else None)

    @property
    def n_geoms(self) -> int:
        return int(self.model.ngeom)

    def image(self, pose) -> np.ndarray:
        """The roof camera's image (H, W) uint8 (grayscale) or (H, W, 3) with the car at pose (x, y, heading)."""
        x, y, th = (float(v) for v in pose)
        if not all(math.isfinite(v) for v in (x, y, th)):
            raise SimError("pose must be finite", field="pose", value=[x, y, th])
        self.data.mocap_pos[self._mocap] = (x, y, 0.0)
        self.data.mocap_quat[self._mocap] = _yaw_quat(th)
        self._mujoco.mj_kinematics(self.model, self.data)
        self._mujoco.mj_camlight(self.model, self.data)
        rgb = self.renderer.render(self.data, [self._view])
        if not self.config.grayscale:
            return rgb.copy()
        return (rgb @ np.array([0.299, 0.587, 0.114])).round().clip(0, 255).astype(np.uint8)

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> "SuburbCamera":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
