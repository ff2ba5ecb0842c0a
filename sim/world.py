"""Build a MuJoCo world (MjSpec -> MjModel) from a :class:`sim.floorplan.FloorPlan`.

Software rendering pays per geom, so static walls, furniture and decorations are merged
into one render-only mesh per material (geom group :data:`VISUAL_GROUP`), while each
solid piece also gets an invisible box collider (group :data:`COLLIDER_GROUP`) that the
robot bumps into and the laser sees (a merged mesh would collide as its convex hull).
Doors, people and searchable objects are mocap bodies (group :data:`DYNAMIC_GROUP`)
moved kinematically by :mod:`sim.dynamics`. The floor and ceiling are planes with a
coarse render grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

import assets
from sim.config import SimConfig
from sim.floorplan import FORMAT, FloorPlan, Furniture, Material, parse_floorplan
from sim.robot import add_robot, yaw_quat
from sim.sensors import add_sensor_mounts

VISUAL_GROUP = 0  # rendered, never collides
DYNAMIC_GROUP = 1  # rendered, collides, laser sees (doors, people, objects)
COLLIDER_GROUP = 3  # hidden, collides, laser sees (static walls and furniture)
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 2  # collide with the robot (2, 1), not with each other
DOOR_THICKNESS = 0.04
FLOOR_GRID = 5.0  # render grid spacing of floor/ceiling planes (fine grids cost a lot)
TEXTURE_PIXELS = 64


@dataclass(frozen=True)
class DoorBody:
    """A sliding door leaf: mocap index, closed centre, unit slide direction along its wall,
    width, height and the thickness of its wall (the doorway's depth).

    Opening slides the leaf by its width into the longer neighbouring wall piece (the
    leaf is thinner than the wall), so an open door never blocks a corridor or a route.
    """

    name: str
    mocap: int
    closed: tuple[float, float]
    slide: tuple[float, float]
    width: float
    height: float
    depth: float

    @property
    def yaw(self) -> float:
        """Direction the leaf slides in (its long axis)."""
        return math.atan2(self.slide[1], self.slide[0])

    @property
    def hinge(self) -> tuple[float, float]:
        """Near end of the fully open leaf: the open leaf spans ``hinge + [0, width] * (cos yaw, sin yaw)``."""
        return (self.closed[0] + self.slide[0] * self.width / 2, self.closed[1] + self.slide[1] * self.width / 2)


@dataclass(frozen=True)
class PersonBody:
    """A walking person: mocap index, height and radius of the capsule."""

    name: str
    mocap: int
    height: float
    radius: float


@dataclass(frozen=True)
class ObjectBody:
    """A searchable object: its mocap index and ground-truth pose (x, y, z, yaw)."""

    name: str
    mocap: int
    pose: tuple[float, float, float, float]


@dataclass
class WorldIndex:
    """Where the world's moving and static parts are in the compiled model."""

    doors: list[DoorBody] = field(default_factory=list)
    people: list[PersonBody] = field(default_factory=list)
    objects: list[ObjectBody] = field(default_factory=list)
    static_colliders: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    floor_geom: int = -1


def start_pose(plan: FloorPlan, place: str | None = None) -> tuple[float, float, float]:
    """Where the robot starts: a named place, else the tour's (first route's) first waypoint facing the second."""
    if place is not None:
        p = plan.place(place)
        return (p.x, p.y, p.theta)
    route = tour_route(plan)
    if route is not None and len(route.points) >= 2:
        (x0, y0), (x1, y1) = route.points[0], route.points[1]
        return (float(x0), float(y0), math.atan2(y1 - y0, x1 - x0))
    if plan.places:
        p = plan.places[0]
        return (p.x, p.y, p.theta)
    cx, cy = plan.rooms[0].centroid
    return (cx, cy, 0.0)


def tour_route(plan: FloorPlan):
    """The route named ``tour`` if any, else the first route, else None."""
    for r in plan.routes:
        if r.name == "tour":
            return r
    return plan.routes[0] if plan.routes else None


def build_spec(plan: FloorPlan, config: SimConfig, pose: tuple[float, float, float] | None = None,
               furniture: tuple[Furniture, ...] | None = None) -> tuple[mujoco.MjSpec, list[tuple[str, Any]]]:
    """The MjSpec of the plan with the robot at ``pose``; ``furniture`` overrides the plan's (displaced)."""
    spec = mujoco.MjSpec()
    spec.modelname = plan.name
    spec.option.timestep = config.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.compiler.degree = False
    spec.stat.extent = 10.0
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.map.znear = 0.01
    spec.visual.map.zfar = 200.0
    furniture = plan.furniture if furniture is None else furniture
    materials = _Materials(spec, plan)
    tags: list[tuple[str, Any]] = []

    xmin, ymin, xmax, ymax = plan.bounds
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    hx, hy = (xmax - xmin) / 2 + 1.0, (ymax - ymin) / 2 + 1.0
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[cx, cy, 0], size=[hx, hy, FLOOR_GRID],
                            material=materials.get(plan.floor_material, "floor"), group=VISUAL_GROUP,
                            contype=WORLD_CONTYPE, conaffinity=WORLD_CONAFFINITY, friction=[1.0, 0.005, 0.0001])
    spec.worldbody.add_geom(name="ceiling", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[cx, cy, plan.ceiling_height],
                            quat=[0, 1, 0, 0], size=[hx, hy, FLOOR_GRID], material=materials.get(plan.ceiling_material, "ceiling"),
                            group=VISUAL_GROUP, contype=0, conaffinity=0)

    # walls, furniture, decorations and ceiling lights: a few meshes over ONE texture atlas,
    # each face with its own patch of its material's repeating texture. Meshes are cut into
    # CHUNK_M squares so each camera view draws (and llvmpipe sets up triangles for) only
    # the chunks in its frustum.
    atlas = TextureAtlas()
    items: list[tuple[tuple, tuple, float, list[int]]] = []
    visible: list[tuple[bool, ...]] = []  # faces in _BOX_FACES order: +x -x +y -y +z -z
    for b in plan.wall_segments_with_gaps(which="all"):
        _add_collider(spec, b.center, b.half_size, b.yaw)
        tex, scale = materials.image(b.material), materials.scale(b.material)
        length, (_, hy, hz) = 2 * b.half_size[0], b.half_size
        n = max(1, int(math.ceil(length / CHUNK_M)))
        c, sn = math.cos(b.yaw), math.sin(b.yaw)
        along = b.center[0] * c + b.center[1] * sn  # texture phase runs along the wall in world metres
        for k in range(n):
            a0 = -length / 2 + k * length / n
            hx = length / (2 * n)
            mid = a0 + hx
            center = (b.center[0] + c * mid, b.center[1] + sn * mid, b.center[2])
            u_left = {2: -(along + a0 + 2 * hx), 3: along + a0}  # +y face looks along -x, -y face along +x
            tiles = [atlas.add(bake_face(tex, scale, 2 * (hx, hy, hz)[ua], 2 * (hx, hy, hz)[va], offset_u=u_left.get(i, 0.0),
                                         max_px=atlas.width - 2))
                     for i, (_, _, (ua, va)) in enumerate(_BOX_FACES)]
            items.append((center, (hx, hy, hz), b.yaw, tiles))
            visible.append((k == n - 1, k == 0, True, True, True, b.center[2] - hz > 0.01))  # inner cuts, bottom: hidden
    for f in furniture:
        center, half = (f.x, f.y, f.size[2] / 2), (f.size[0] / 2, f.size[1] / 2, f.size[2] / 2)
        _add_collider(spec, center, half, f.theta)
        tex = materials.image(f.material or f"furniture:{f.type}")
        scale = materials.scale(f.material) if f.material else 1.0
        tiles = [atlas.add(bake_face(tex, scale, 2 * half[ua], 2 * half[va])) for _, _, (ua, va) in _BOX_FACES]
        items.append((center, half, f.theta, tiles))
        visible.append((True, True, True, True, True, False))  # the bottom stands on the floor
    edge = atlas.add(np.full((2, 2, 3), 200, np.uint8))
    for dec in plan.decoration_placements():
        # a thin slab facing ``facing``: its x axis is the wall normal, its +x face the picture
        front = atlas.add(materials.image(f"decoration:{dec.texture_key}"))
        items.append((dec.center, (0.004, dec.width / 2, dec.height / 2), dec.facing, [front] + [edge] * 5))
        visible.append((True, False, False, False, False, False))  # only the picture: edges are 8 mm
    lamp = atlas.add(np.full((2, 2, 3), 255, np.uint8))
    for light in plan.lights:
        items.append(((light.x, light.y, plan.ceiling_height - 0.01), (0.3, 0.3, 0.01), 0.0, [lamp] * 6))
        visible.append((False, False, False, False, False, True))  # seen from below only
    if items:
        image, rects = atlas.pack()
        tex = spec.add_texture(name="tex:atlas", type=mujoco.mjtTexture.mjTEXTURE_2D, width=image.shape[1],
                               height=image.shape[0], nchannel=3)
        tex.data = image.tobytes()
        mat = spec.add_material(name="atlas", specular=0.05, shininess=0.1)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "tex:atlas"
        cells: dict[tuple[int, int], list[int]] = {}
        for i, (center, *_rest) in enumerate(items):
            cells.setdefault((int(math.floor(center[0] / CHUNK_M)), int(math.floor(center[1] / CHUNK_M))), []).append(i)
        for k, (_, members) in enumerate(sorted(cells.items())):
            verts, faces, uv = merged_box_mesh([items[i][:3] for i in members], 1.0,
                                               face_rects=np.array([[rects[t] for t in items[i][3]] for i in members]),
                                               keep=np.array([visible[i] for i in members]))
            if len(faces):
                _add_static_mesh(spec, f"static_{k}", verts, faces, uv, "atlas")

    # a soft overhead light; its strength is scaled by the lighting schedule
    spec.worldbody.add_light(name="sun", pos=[cx, cy, plan.ceiling_height + 5], dir=[0.2, 0.1, -1],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=False,
                             diffuse=[0.6, 0.6, 0.6], specular=[0, 0, 0])

    for d in plan.doors:
        wall = plan.wall(d.wall)
        ux, uy = wall.direction
        room_after = wall.length - (d.position + d.width / 2)
        sign = 1.0 if room_after >= d.position - d.width / 2 else -1.0
        body = spec.worldbody.add_body(name=f"door:{d.id}", mocap=True, pos=[d.center[0], d.center[1], 0],
                                       quat=yaw_quat(wall.yaw))
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, d.height / 2],
                      size=[d.width / 2 - 0.01, min(DOOR_THICKNESS, wall.thickness * 0.6) / 2, d.height / 2 - 0.005],
                      material=materials.get(None, "door"), group=DYNAMIC_GROUP,
                      contype=WORLD_CONTYPE, conaffinity=WORLD_CONAFFINITY)
        tags.append(("door", (d.id, tuple(d.center), (sign * ux, sign * uy), d.width, d.height, wall.thickness)))
    for p in plan.people if config.people else ():
        x, y = p.position_at(0.0)
        body = spec.worldbody.add_body(name=f"person:{p.id}", mocap=True, pos=[float(x), float(y), 0])
        # seen by cameras and the laser but no contact: a mocap body has infinite mass and
        # would bowl the robot over; the simulator flags overlaps with people as collisions
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, p.radius, 0, 0, p.height - p.radius],
                      size=[p.radius, 0, 0], rgba=[0.25, 0.3, 0.55, 1], group=DYNAMIC_GROUP, contype=0, conaffinity=0)
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[0, 0, p.height - 0.1], size=[0.11, 0, 0],
                      rgba=[0.85, 0.7, 0.6, 1], group=DYNAMIC_GROUP, contype=0, conaffinity=0)
        tags.append(("person", (p.id, p.height, p.radius)))
    if config.objects:
        for obj in plan.objects:
            mesh_file = assets.path("objects", f"{obj.name}.obj")
            if not Path(mesh_file).is_file():
                continue  # objects are optional assets; a missing mesh is skipped
            x, y, z, yaw = _object_pose(plan, furniture, obj)
            spec.add_mesh(name=f"mesh:{obj.name}", file=str(mesh_file))
            body = spec.worldbody.add_body(name=f"object:{obj.name}", mocap=True, pos=[x, y, z], quat=yaw_quat(yaw))
            label = assets.path("objects", f"{obj.name}.png")
            look: dict[str, Any] = {"rgba": _object_rgba(obj.name)}
            if Path(label).is_file():  # the printed label, from sim.object_assets
                spec.add_texture(name=f"tex:object:{obj.name}", type=mujoco.mjtTexture.mjTEXTURE_2D, file=str(label))
                mat = spec.add_material(name=f"object:{obj.name}", specular=0.1, shininess=0.2)
                mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex:object:{obj.name}"
                look = {"material": f"object:{obj.name}"}
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"mesh:{obj.name}", group=DYNAMIC_GROUP,
                          contype=0, conaffinity=0, **look)
            tags.append(("object", (obj.name, (x, y, z, yaw))))

    pose = start_pose(plan, config.start_place) if pose is None else pose
    robot = add_robot(spec, config.robot, pose)
    add_sensor_mounts(spec, robot, config.sensors, config.robot.wheel_radius)
    return spec, tags


def compile_world(plan: FloorPlan, config: SimConfig, pose: tuple[float, float, float] | None = None,
                  furniture: tuple[Furniture, ...] | None = None) -> tuple[mujoco.MjModel, WorldIndex]:
    """Compile the world of ``plan`` and index its moving parts."""
    spec, tags = build_spec(plan, config, pose, furniture)
    model = spec.compile()
    return model, index_world(model, tags)


def index_world(model: mujoco.MjModel, tags) -> WorldIndex:
    """The moving parts (doors, people, objects) of a model compiled from :func:`build_spec`'s
    spec, from its ``tags``: what :class:`sim.dynamics.WorldDynamics` poses."""
    index = WorldIndex()
    for kind, info in tags:
        if kind == "door":
            name, closed, slide, width, height, depth = info
            index.doors.append(DoorBody(name, int(model.body_mocapid[model.body(f"door:{name}").id]),
                                        closed, slide, width, height, depth))
        elif kind == "person":
            name, height, radius = info
            index.people.append(PersonBody(name, int(model.body_mocapid[model.body(f"person:{name}").id]), height, radius))
        elif kind == "object":
            name, opose = info
            index.objects.append(ObjectBody(name, int(model.body_mocapid[model.body(f"object:{name}").id]), opose))
    index.static_colliders = np.flatnonzero((model.geom_group == COLLIDER_GROUP) & (model.geom_bodyid == 0))
    index.floor_geom = model.geom("floor").id
    return index


def _add_collider(spec: mujoco.MjSpec, center, half, yaw: float) -> None:
    """An invisible box the robot bumps into and the laser sees."""
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(center), size=list(half), quat=yaw_quat(yaw),
                            group=COLLIDER_GROUP, contype=WORLD_CONTYPE, conaffinity=WORLD_CONAFFINITY,
                            rgba=[0.5, 0.5, 0.5, 1])


def _add_static_mesh(spec: mujoco.MjSpec, name: str, verts, faces, uv, material: str) -> None:
    """A render-only mesh in world coordinates."""
    spec.add_mesh(name=name, uservert=verts.ravel().tolist(), userface=faces.ravel().tolist(),
                  usertexcoord=uv.ravel().tolist(), inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
    spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, material=material,
                            group=VISUAL_GROUP, contype=0, conaffinity=0)


ATLAS_PPM = 20.0  # atlas pixels per metre of wall and furniture surface
CHUNK_M = 6.0  # static meshes are cut into squares this wide for per-view culling


def bake_face(texture: np.ndarray, scale: float, width_m: float, height_m: float, ppm: float = ATLAS_PPM,
              max_px: int = 4096, offset_u: float = 0.0) -> np.ndarray:
    """The repeating ``texture`` (one repeat = ``scale`` m) laid over a face of the given size.

    ``offset_u`` (m) is where the face's left edge falls in the texture's repeat, so the
    pieces of a cut wall continue one pattern.
    """
    w = max(2, min(max_px, int(round(width_m * ppm))))
    h = max(2, min(max_px, int(round(height_m * ppm))))
    th, tw = texture.shape[:2]
    cols = np.floor((offset_u + np.arange(w) * (width_m / w)) / scale * tw).astype(int) % tw
    rows = (np.arange(h) * (height_m / h) / scale * th).astype(int) % th
    return texture[rows[:, None], cols[None, :]]


class TextureAtlas:
    """Packs many small images into one texture (shelf packing, 1-pixel replicated borders)."""

    def __init__(self, width: int = 1024) -> None:
        self.width = width
        self.images: list[np.ndarray] = []

    def add(self, image: np.ndarray) -> int:
        img = np.ascontiguousarray(image[..., :3], np.uint8)
        if img.shape[1] > self.width - 2:
            img = img[:, : self.width - 2]
        self.images.append(img)
        return len(self.images) - 1

    def pack(self) -> tuple[np.ndarray, list[tuple[float, float, float, float]]]:
        """The atlas image and each image's UV rectangle (u0, v0, u1, v1), v = 0 at the first row."""
        order = sorted(range(len(self.images)), key=lambda i: -self.images[i].shape[0])
        places = [None] * len(self.images)
        x = y = shelf = 0
        for i in order:
            h, w = self.images[i].shape[:2]
            if x + w + 2 > self.width:
                x, y, shelf = 0, y + shelf, 0
            places[i] = (x + 1, y + 1)
            x += w + 2
            shelf = max(shelf, h + 2)
        height = max(8, int(np.ceil((y + shelf) / 8) * 8))
        atlas = np.zeros((height, self.width, 3), np.uint8)
        rects = []
        for i, img in enumerate(self.images):
            h, w = img.shape[:2]
            px, py = places[i]
            atlas[py - 1 : py + h + 1, px - 1 : px + w + 1] = np.pad(img, ((1, 1), (1, 1), (0, 0)), mode="edge")
            # texel centres of the first and last pixels: no bleeding from neighbours
            rects.append(((px + 0.5) / self.width, (py + 0.5) / height, (px + w - 0.5) / self.width, (py + h - 0.5) / height))
        return atlas, rects


def _object_pose(plan: FloorPlan, furniture: tuple[Furniture, ...], obj) -> tuple[float, float, float, float]:
    f = next(fi for fi in furniture if fi.id == obj.furniture)
    c, s = math.cos(f.theta), math.sin(f.theta)
    dx, dy = obj.offset
    return (f.x + c * dx - s * dy, f.y + s * dx + c * dy, f.size[2], f.theta + obj.yaw)


def _object_rgba(name: str) -> list[float]:
    h = sum(ord(ch) * (i + 1) for i, ch in enumerate(name))
    rng = np.random.default_rng(h)
    return [*rng.uniform(0.2, 0.95, 3).tolist(), 1.0]


_BOX_FACES = (  # (axis, sign): the two in-face axes (u, v)
    (0, 1, (1, 2)), (0, -1, (1, 2)), (1, 1, (0, 2)), (1, -1, (0, 2)), (2, 1, (0, 1)), (2, -1, (0, 1)),
)


def merged_box_mesh(boxes: list[tuple[tuple[float, float, float], tuple[float, float, float], float]],
                    tex_scale: float = 1.0, face_rects: np.ndarray | None = None,
                    keep: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (N, 3), triangles (M, 3) and per-vertex UVs (N, 2) of many yawed boxes.

    Each face has its own four vertices so textures tile in metres (``tex_scale`` metres
    per repeat) along the face; triangles wind outward. With ``face_rects`` (n, 6, 4) each
    face instead spans its own atlas rectangle (u0, v0, u1, v1), picture upright as seen
    from outside (faces in the order of ``_BOX_FACES``). ``keep`` (n, 6) bool drops
    faces nobody can see (a box's bottom on the floor, the back of a poster).
    """
    centers = np.asarray([b[0] for b in boxes], float)
    halves = np.asarray([b[1] for b in boxes], float)
    yaws = np.asarray([b[2] for b in boxes], float)
    n = len(boxes)
    cos_y, sin_y = np.cos(yaws), np.sin(yaws)
    center_local = np.column_stack([centers[:, 0] * cos_y + centers[:, 1] * sin_y,
                                    -centers[:, 0] * sin_y + centers[:, 1] * cos_y, centers[:, 2]])
    corner_sets, uv_sets = [], []
    for axis, sign, (ua, va) in _BOX_FACES:
        local = np.zeros((4, 3))
        local[:, axis] = sign
        # counter-clockwise seen from outside
        quad_u = np.array([-1, 1, 1, -1], float)
        quad_v = np.array([-1, -1, 1, 1], float)
        orient = np.cross(np.eye(3)[ua], np.eye(3)[va])[axis] * sign
        if orient < 0:
            quad_u = -quad_u
        local[:, ua] = quad_u
        local[:, va] = quad_v
        pts = local[None, :, :] * halves[:, None, :]  # (n, 4, 3)
        if face_rects is not None:
            k = len(uv_sets)
            r = face_rects[:, k, :]  # (n, 4)
            # horizontal picture axis: the in-face axis that runs to the viewer's right
            s_ = (quad_u * orient + 1) / 2 if ua != 2 else (quad_u + 1) / 2
            t_ = (1 - quad_v) / 2  # v = 0 at the picture's top row
            uv_sets.append(np.stack([r[:, None, 0] + s_[None] * (r[:, None, 2] - r[:, None, 0]),
                                     r[:, None, 1] + t_[None] * (r[:, None, 3] - r[:, None, 1])], axis=-1))
        else:
            # tile in metres, offset by the box position so neighbouring boxes line up
            uv_sets.append(np.stack([(pts[:, :, ua] + center_local[:, ua, None]) / tex_scale,
                                     (pts[:, :, va] + center_local[:, va, None]) / tex_scale], axis=-1))
        corner_sets.append(pts)
    local = np.concatenate(corner_sets, axis=1)  # (n, 24, 3)
    uv = np.concatenate(uv_sets, axis=1)  # (n, 24, 2)
    c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
    world = np.empty_like(local)
    world[..., 0] = c * local[..., 0] - s * local[..., 1] + centers[:, None, 0]
    world[..., 1] = s * local[..., 0] + c * local[..., 1] + centers[:, None, 1]
    world[..., 2] = local[..., 2] + centers[:, None, 2]
    quads_xyz = world.reshape(n * 6, 4, 3)
    quads_uv = uv.reshape(n * 6, 4, 2)
    if keep is not None:
        mask = np.asarray(keep, bool).reshape(n * 6)
        quads_xyz, quads_uv = quads_xyz[mask], quads_uv[mask]
    quad = np.array([[0, 1, 2], [0, 2, 3]])
    faces = (quad[None] + 4 * np.arange(len(quads_xyz))[:, None, None]).reshape(-1, 3)
    return quads_xyz.reshape(-1, 3), faces.astype(np.int32), quads_uv.reshape(-1, 2)


class _Materials:
    """MjSpec materials for the plan's named materials, created on first use."""

    _DEFAULT_RGB = {
        "floor": (150, 140, 125), "ceiling": (235, 235, 230), "door": (140, 95, 60), "light_panel": (255, 255, 245),
    }

    def __init__(self, spec: mujoco.MjSpec, plan: FloorPlan) -> None:
        self.spec = spec
        self.plan = plan
        self.known = {m.name: m for m in plan.materials}
        self.made: dict[str, str] = {}
        self._images: dict[str, np.ndarray] = {}

    def scale(self, key: str) -> float:
        m = self.known.get(key)
        return m.scale if m is not None and m.scale > 0 else 1.0

    def image(self, key: str) -> np.ndarray:
        """The RGB texture of a material name or ``decoration:<texture_key>`` (generated once)."""
        if key not in self._images:
            lookup = key.split(":", 1)[1] if key.startswith("decoration:") else key
            self._images[key] = _texture_image(self.plan, self.known.get(lookup), lookup)
        return self._images[key]

    def get(self, key: str | None, fallback: str) -> str:
        key = key or fallback
        if key in self.made:
            return self.made[key]
        name = f"mat{len(self.made)}"
        image = self.image(key)
        tex = self.spec.add_texture(name=f"tex:{name}", type=mujoco.mjtTexture.mjTEXTURE_2D,
                                    width=image.shape[1], height=image.shape[0], nchannel=3)
        tex.data = np.ascontiguousarray(image, np.uint8).tobytes()
        mat = self.spec.add_material(name=name)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex:{name}"
        mat.specular = 0.05
        mat.shininess = 0.1
        if key in ("floor", "ceiling") or key == self.plan.floor_material or key == self.plan.ceiling_material:
            scale = self.scale(key)
            mat.texuniform = True
            mat.texrepeat = [1.0 / scale, 1.0 / scale]
        if key == "light_panel":
            mat.emission = 0.8
        self.made[key] = name
        return name


def _texture_image(plan: FloorPlan, material: Material | None, key: str) -> np.ndarray:
    """The RGB texture of a material: from :mod:`sim.textures` when it can make it, else a seeded fallback."""
    try:
        from sim import textures  # written alongside; optional until it exists
    except ImportError:  # pragma: no cover - depends on build order
        textures = None
    if textures is not None:
        for fn_name, arg in (("material_texture", material), ("texture_for_key", key)):
            fn = getattr(textures, fn_name, None)
            if fn is not None and (arg is not None):
                try:
                    img = np.asarray(fn(arg) if fn_name == "material_texture" else fn(plan, key))
                    if img.ndim == 3 and img.shape[2] >= 3:
                        return img[..., :3].astype(np.uint8)
                except Exception:  # fall back to the built-in look
                    pass
    return _fallback_texture(material, key, plan.seed)


def _fallback_texture(material: Material | None, key: str, seed: int) -> np.ndarray:
    """A deterministic two-tone noisy texture so surfaces are not featureless."""
    h = sum(ord(ch) * (i + 7) for i, ch in enumerate(key)) + 7919 * seed
    rng = np.random.default_rng(h)
    if material is not None:
        c1, c2 = np.array(material.color, float), np.array(material.color2, float)
    else:
        base = _Materials._DEFAULT_RGB.get(key.split(":")[0] if ":" not in key else key, None)
        c1 = np.array(base if base is not None else rng.integers(60, 230, 3), float)
        c2 = c1 * 0.8
    n = TEXTURE_PIXELS
    mix = rng.random((n // 8, n // 8))
    mix = np.kron(mix, np.ones((8, 8)))
    img = c1[None, None, :] * (1 - mix[..., None]) + c2[None, None, :] * mix[..., None]
    img += rng.normal(0, 6, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def box_room_plan(width: float = 6.0, depth: float = 4.0, height: float = 2.5, thickness: float = 0.1,
                  furniture: list[dict] | None = None, seed: int = 0, name: str = "box_room",
                  extra: dict[str, Any] | None = None) -> FloorPlan:
    """A single rectangular room [0, width] x [0, depth] built in code (tests, examples).

    Walls are ``w0`` (y = 0), ``w1`` (x = width), ``w2`` (y = depth), ``w3`` (x = 0).
    ``extra`` entries (file-format keys: doors, people, materials...) are merged in.
    """
    corners = [(0, 0), (width, 0), (width, depth), (0, depth)]
    walls = [
        {"id": f"w{i}", "start": list(corners[i]), "end": list(corners[(i + 1) % 4]), "material": "wall"}
        for i in range(4)
    ]
    data = {
        "format": FORMAT,
        "name": name,
        "seed": seed,
        "defaults": {"wall_thickness": thickness, "wall_height": height, "wall_material": "wall"},
        "ceiling_height": height,
        "materials": {"wall": {"pattern": "noise", "color": [200, 190, 170], "color2": [150, 140, 130]}},
        "rooms": [{"name": "room", "kind": "room", "polygon": [list(c) for c in corners]}],
        "walls": walls,
        "furniture": furniture or [],
        "routes": [{"name": "tour", "waypoints": [[1.0, depth / 2], [width - 1.0, depth / 2]]}],
    }
    for key, value in (extra or {}).items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        elif isinstance(value, list) and isinstance(data.get(key), list) and key != "routes":
            data[key] = data[key] + value
        else:
            data[key] = value
    return parse_floorplan(data, file=f"<{name}>")
