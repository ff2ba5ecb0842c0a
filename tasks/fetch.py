"""The Fetch task (paper 004, experiment 3): "fetch the rice from the kitchen".

The world is the Delivery task's (:class:`tasks.delivery.DeliveryTask`: floor, robot,
sensors, geodesic distances, the guide's tour), with the floor's objects left by the seed on
the desks, tables, counters and shelves of the fetch rooms (:func:`sim.object_assets.place_objects`).
The observation is Delivery-v0's (cameras, ``odometry``, ``laser``) with the pan-tilt-zoom
image, ``ptz_state`` (pan deg, tilt deg, zoom, moving) and the ``instruction`` (a ``Dict`` of
``Discrete`` ``object`` and ``room`` indices into :attr:`FetchTask.object_names` and
:attr:`FetchTask.room_names`). The action is a ``Dict``: ``motion`` (v m/s, omega rad/s),
``ptz`` (pan deg, tilt deg, zoom targets; out of range or NaN raises), ``declare``
(:data:`DECLARATIONS`: 0 nothing, 1 "the object is here", 2 "it is absent") and ``position``
(the object's estimated (x, y) in metres in the robot's own frame at that step: x ahead, y
to the left; the robot needs no world frame to say where the object is).

The episode terminates only on a declaration, judged then from ground truth: "here" is a
success when the declared point is within ``success_radius_m`` of the object's centre, the
object is in the PTZ camera's view (inside the frame and not hidden, a ray from the
camera), and the robot is in the named room; "absent" is a success when the object is not
in the named room (the episode removed it). Any other declaration is a false declaration.
Without one the episode is truncated at ``time_limit_s``.

Episodes continue (``options={"continue": True}``) as in Delivery: the robot, its clock and
the objects stay (a ``start`` given with it puts the robot there, the clock and objects stay). Before a continued episode whose object was asked for before (so the
robot may have searched for it), the seed moves it elsewhere in its room with probability
``move_probability`` or removes it with ``remove_probability`` (``options["change"]``:
``"move"``, ``"remove"`` or ``"none"`` forces it). A ``tour`` episode is the guide's
(``info["guide_action"]``, with ``tour_place`` and ``tour_room``: the teacher names the
place and the room at each stop), room by room through each fetch room's place and
``tour_views_per_room`` spots spread over it; the agent's declaration when the guide says the tour is
over ends it, unjudged.

Ground truth (object positions, the robot's pose, verdicts) is only in ``info``; an agent
reads only :data:`AGENT_INFO_KEYS` of it (:class:`tasks.wrappers.AgentInfo`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping

import gymnasium as gym
import numpy as np

from tasks.delivery import DeliveryConfig, DeliveryTask, GeodesicField, _free_point, _load_plan, config_with
from tasks.errors import TaskError, check_config_fields

# The keys of ``info`` an agent may read: the guide's words on a tour
AGENT_INFO_KEYS = ("tour_place", "tour_room", "guide_action")

DECLARATIONS = ("none", "here", "absent")
# How an episode ended ("" while it runs); all but the last two follow a declaration
OUTCOMES = ("success", "wrong_position", "not_in_view", "wrong_room", "object_absent", "object_present",
            "tour_done", "timed_out")
JUDGED = OUTCOMES[:6]

# supports objects may be left on (sim.object_assets.PlacementConfig's)
REMOVED_Z_M = -20.0  # a removed object is put this far below the floor (no camera or laser sees it)


def _world_default() -> DeliveryConfig:
    return DeliveryConfig(floor="office_small", sensors={"ptz": {"width": 640, "height": 480}, "laser": {}},
                          doors=False, people=False, time_limit_s=1200.0)


@dataclass(frozen=True)
class FetchConfig:
    """A Fetch world: the Delivery world (``world``) and what is fetched where.

    * ``objects``: the objects to fetch (empty: every object of the floor's plan that has a mesh);
    * ``rooms``: the rooms objects are left in and instructions name (empty: every room
      with a desk, table, counter, lab bench, shelf or cabinet and a place to tour);
    * ``move_probability`` / ``remove_probability``: per continued episode, after the
      object was asked for before;
    * ``success_radius_m``: the declared point must be this near the object's centre;
    * ``max_top_m``: objects are left on tops at most this high (on a 1.8 m shelf a 1 m
      camera sees only the shelf's side).
    """

    world: DeliveryConfig = field(default_factory=_world_default)
    objects: tuple[str, ...] = ()
    rooms: tuple[str, ...] = ()
    move_probability: float = 0.15
    remove_probability: float = 0.15
    success_radius_m: float = 0.5
    position_limit_m: float = 20.0   # the declared position's Box bound (m, robot frame)
    success_bonus: float = 10.0
    false_penalty: float = 1.0
    time_cost_per_s: float = 0.01
    min_spacing_m: float = 0.3       # a moved object keeps this far from the others
    max_top_m: float = 1.2           # objects stand on tops at most this high (the 1 m camera sees onto them)
    tour_views_per_room: int = 3     # the guide also stops at this many spots spread over each fetch room
    tour_view_spacing_m: float = 2.0 # ... at least this far from each other and the room's place ...
    tour_view_clearance_m: float = 0.4  # ... and this much further from obstacles than the guide's own clearance

    def __post_init__(self) -> None:
        check_config_fields(self, "fetch", positive=("success_radius_m", "position_limit_m", "max_top_m"),
                            fractions=("move_probability", "remove_probability"))
        if self.move_probability + self.remove_probability > 1:
            raise TaskError("move_probability + remove_probability must be <= 1", field="fetch.remove_probability",
                            value=self.remove_probability)


FETCH_FIELDS = tuple(f.name for f in fields(FetchConfig) if f.name != "world")
WORLD_FIELDS = tuple(DeliveryConfig.__dataclass_fields__)
EPISODE_OPTIONS = ("object", "room", "start", "continue", "tour", "time_limit_s", "change")


def fetch_config_with(config: FetchConfig, overrides: Mapping[str, Any], where: str = "kwargs") -> FetchConfig:
    """``config`` with fields replaced: fetch fields by name, Delivery world fields (``floor``,
    ``sensors``, ...) into ``world``; unknown keys raise TaskError naming them."""
    fetch, world = {}, {}
    for key, value in overrides.items():
        if key in FETCH_FIELDS:
            fetch[key] = tuple(value) if key in ("objects", "rooms") else value
        elif key in WORLD_FIELDS:
            world[key] = value
        elif key == "world" and isinstance(value, Mapping):
            world.update(value)
        else:
            raise TaskError(f"unknown option (known: {', '.join(sorted(FETCH_FIELDS + WORLD_FIELDS))})",
                            field=f"{where}.{key}", value=value)
    return replace(config, world=config_with(config.world, world, where), **fetch)


def _catalogue_heights() -> dict[str, float]:
    from sim.object_assets import load_catalogue

    return {e["name"]: float(e["size_m"][2]) for e in load_catalogue()}


class FetchTask(DeliveryTask):
    """Fetch an object from a room; see the module docstring. Build with a :class:`FetchConfig`."""

    def __init__(self, config: FetchConfig | None = None) -> None:
        from sim.object_assets import PlacementConfig

        self.fetch_config = fc = config or FetchConfig()
        plan = _load_plan(fc.world)
        self.placement = PlacementConfig(max_top_m=float(fc.max_top_m))
        furnished = {plan.room_at(f.x, f.y) for f in plan.furniture
                     if f.type in self.placement.supports and f.size[2] <= fc.max_top_m} - {None}
        toured = {plan.room_at(p.x, p.y): p.name for p in plan.places}
        rooms = tuple(fc.rooms) or tuple(r.name for r in plan.rooms if r.name in furnished and r.name in toured)
        known_rooms = {r.name for r in plan.rooms}
        for r in rooms:
            if r not in known_rooms:
                raise TaskError(f"no room of that name on floor {plan.name!r} (known: {', '.join(sorted(known_rooms))})",
                                field="fetch.rooms", value=r)
            if r not in furnished:
                raise TaskError("the room has nothing to leave objects on", field="fetch.rooms", value=r)
        if not rooms:
            raise TaskError("the floor has no furnished room with a place", field="fetch.rooms", value=plan.name)
        # the guide tours a place in every fetch room (and the charger, where the robot docks)
        places = tuple(fc.world.places) or tuple(p.name for p in plan.places
                                                 if plan.room_at(p.x, p.y) in rooms or p.kind == "charger")
        self.room_names = rooms
        super().__init__(replace(fc.world, places=places))
        present = [o.name for o in self.sim.index.objects]
        objects = tuple(fc.objects) or tuple(present)
        for o in objects:
            if o not in present:
                raise TaskError(f"no object of that name on floor {plan.name!r} (known: {', '.join(present)})",
                                field="fetch.objects", value=o)
        if not objects:
            raise TaskError("the floor has no objects to fetch", field="fetch.objects", value=plan.name)
        self.object_names = objects
        self._heights = _catalogue_heights()
        self._spaces()
        self._poses: dict[str, tuple[float, float, float, float]] = {}
        self._asked: set[str] = set()
        self._last_room: dict[str, str] = {}
        self._placed = False
        self._view_names = self._add_room_views()

    # -- the guide's tour ---------------------------------------------------------------
    def _add_room_views(self) -> tuple[str, ...]:
        """Spots spread over each fetch room (farthest-point choice over the guide's free cells
        inside it, from the room's place) added to the plan as tour places, so the tour shows
        the robot round the room, not only its place; the guide names the room at each."""
        from matplotlib.path import Path as PolyPath

        from sim.floorplan import Place

        fc = self.fetch_config
        if fc.tour_views_per_room == 0:
            return ()
        from scipy import ndimage

        g = self.guide_grid()
        # spots with room to stand and turn: this far inside the guide's free space (its
        # clearance is already counted), in the part of it the charger's side reaches
        open_ = ndimage.distance_transform_edt(g.free) * g.resolution >= fc.tour_view_clearance_m
        labels, _ = ndimage.label(g.free)
        p0 = self.plan.place(self.place_names[0])
        r0, c0 = g.world_to_cell(p0.x, p0.y)
        open_ &= labels == labels[int(r0), int(c0)]
        rows, cols = np.nonzero(open_)
        xs, ys = g.cell_to_world(rows, cols)
        pts = np.column_stack([xs, ys])[:: max(1, int(round(0.2 / g.resolution)))]
        extra = []
        for room in self.room_names:
            inside = pts[PolyPath(self.plan.room(room).vertices).contains_points(pts)]
            chosen = [np.array([self.plan.place(n).x, self.plan.place(n).y]) for n in self.place_names
                      if self.plan.room_at(self.plan.place(n).x, self.plan.place(n).y) == room]
            if not len(inside) or not chosen:
                continue
            gap = np.min([np.hypot(*(inside - c).T) for c in chosen], axis=0)
            k = 0
            while k < fc.tour_views_per_room:
                i = int(np.argmax(gap))
                if gap[i] < fc.tour_view_spacing_m:
                    break
                if self.plan.room_at(*inside[i]) != room:  # where rooms overlap, the plan's room there
                    gap[i] = 0.0
                    continue
                k += 1
                extra.append(Place(f"{room}_view_{k - 1}", float(inside[i, 0]), float(inside[i, 1]), 0.0, "other"))
                gap = np.minimum(gap, np.hypot(*(inside - inside[i]).T))
        self.plan = self.plan.with_changes(places=self.plan.places + tuple(extra))
        return tuple(p.name for p in extra)

    def _init_tour(self, frame, goal) -> None:
        """The guide's stops: room by room (nearest room next), in each its place and spots
        nearest first, then back to the start."""
        from tasks.delivery import TourPlan

        here = self._nearest_place(frame.x, frame.y)
        xy = {n: np.array([self.plan.place(n).x, self.plan.place(n).y]) for n in self.place_names + self._view_names}
        by_room: dict[str, list[str]] = {}
        for n in xy:
            if n != here:
                by_room.setdefault(self.plan.room_at(*xy[n]) or "", []).append(n)
        stops = [here]
        while by_room:
            room = min(by_room, key=lambda r: min(float(np.hypot(*(xy[n] - xy[stops[-1]]))) for n in by_room[r]))
            left = by_room.pop(room)
            while left:
                k = int(np.argmin([float(np.hypot(*(xy[n] - xy[stops[-1]]))) for n in left]))
                stops.append(left.pop(k))
        self.tour_plan = TourPlan(self, tuple(stops + [here]), frame)

    # -- spaces ------------------------------------------------------------------------
    def _spaces(self) -> None:
        super()._spaces()
        if not hasattr(self, "object_names"):
            return  # the Delivery world is built before the objects are known
        ptz = self.sim_config.sensors.ptz
        if ptz is None:
            raise TaskError("Fetch needs the pan-tilt-zoom camera", field="sensors.ptz", value=None)
        obs = dict(self.observation_space.spaces)
        obs.pop("goal")
        self.ptz_low = np.array([ptz.pan_min_deg, ptz.tilt_min_deg, ptz.zoom_min], np.float32)
        self.ptz_high = np.array([ptz.pan_max_deg, ptz.tilt_max_deg, ptz.zoom_max], np.float32)
        obs["ptz_state"] = gym.spaces.Box(np.r_[self.ptz_low, 0.0].astype(np.float32),
                                          np.r_[self.ptz_high, 1.0].astype(np.float32), (4,), np.float32)
        obs["instruction"] = gym.spaces.Dict({"object": gym.spaces.Discrete(len(self.object_names)),
                                              "room": gym.spaces.Discrete(len(self.room_names))})
        self.observation_space = gym.spaces.Dict(obs)
        lim = float(self.fetch_config.position_limit_m)
        self.action_space = gym.spaces.Dict({
            "motion": self.motion_space,
            "ptz": gym.spaces.Box(self.ptz_low, self.ptz_high, (3,), np.float32),
            "declare": gym.spaces.Discrete(len(DECLARATIONS)),
            "position": gym.spaces.Box(-lim, lim, (2,), np.float32),
        })

    # -- objects -------------------------------------------------------------------------
    def _place_all(self, rng: np.random.Generator) -> None:
        from sim.object_assets import place_objects

        rooms = [self.room_names[int(rng.integers(len(self.room_names)))] for _ in self.object_names]
        self._poses = {}
        for name, room in zip(self.object_names, rooms):
            self._poses[name] = self._place_one(name, room, rng, place_objects)

    def _place_one(self, name: str, room: str, rng: np.random.Generator, place_objects) -> tuple:
        others = np.array([p[:2] for n, p in self._poses.items() if n != name and p[2] > REMOVED_Z_M / 2]).reshape(-1, 2)
        for _ in range(50):
            (placement,) = place_objects(self.plan, [name], rng, rooms=[room], config=self.placement)
            pose = tuple(float(v) for v in self.plan.object_pose(placement))
            if not len(others) or np.hypot(*(others - pose[:2]).T).min() >= self.fetch_config.min_spacing_m:
                return pose
        raise TaskError("no free place found for the object", field="fetch.objects", value=name)

    def _apply_objects(self) -> None:
        """Write the episode's object poses into the simulator (its dynamics hold them there)."""
        from sim.world import ObjectBody

        index = self.sim.index
        index.objects[:] = [ObjectBody(o.name, o.mocap, self._poses.get(o.name, o.pose)) for o in index.objects]
        self.sim.dynamics.apply(self.sim.model, self.sim.data, self.sim.t)

    def present(self, name: str) -> bool:
        return self._poses[name][2] > REMOVED_Z_M / 2

    def object_room(self, name: str) -> str | None:
        """Ground truth: the room the object is in (None: removed)."""
        if not self.present(name):
            return None
        x, y = self._poses[name][:2]
        return self.plan.room_at(x, y)

    # -- episode ---------------------------------------------------------------------------
    def initialize_episode(self, rng: np.random.Generator, options: Mapping[str, Any], seeded: bool) -> None:
        from sim.object_assets import place_objects

        opts = dict(options)
        unknown = sorted(set(opts) - set(EPISODE_OPTIONS))
        if unknown:
            raise TaskError(f"unknown option (known: {', '.join(EPISODE_OPTIONS)})", field=f"options.{unknown[0]}",
                            value=opts[unknown[0]])
        obj, room, change = opts.get("object"), opts.get("room"), opts.get("change")
        if obj is not None and obj not in self.object_names:
            raise TaskError(f"unknown object (known: {', '.join(self.object_names)})", field="options.object", value=obj)
        if room is not None and room not in self.room_names:
            raise TaskError(f"unknown room (known: {', '.join(self.room_names)})", field="options.room", value=room)
        if change is not None and change not in ("none", "move", "remove"):
            raise TaskError("must be 'none', 'move' or 'remove'", field="options.change", value=change)
        tour = bool(opts.get("tour", False))
        cont = bool(opts.get("continue", False)) and self._placed and not seeded
        if not cont:
            self._place_all(rng)
            self._asked = set()
            self._last_room = {}
            self._placed = True
        if obj is None:
            obj = self.object_names[int(rng.integers(len(self.object_names)))]
        self.changed = "none"
        if cont and not tour and obj in self._asked and self.present(obj):
            u = float(rng.random())
            fc = self.fetch_config
            drawn = "move" if u < fc.move_probability else "remove" if u < fc.move_probability + fc.remove_probability else "none"
            self.changed = change if change is not None else drawn
        elif change is not None and change != "none" and not tour:
            self.changed = change if self.present(obj) else "none"
        if self.changed == "move":
            self._poses[obj] = self._place_one(obj, self.object_room(obj), rng, place_objects)
        elif self.changed == "remove":
            x, y, _, yaw = self._poses[obj]
            self._poses[obj] = (x, y, REMOVED_Z_M, yaw)
        if room is None:
            room = self.object_room(obj) or self._last_room.get(obj, self.room_names[0])
        if self.present(obj):
            self._last_room[obj] = self.object_room(obj)
        if not tour:
            self._asked.add(obj)
        self.instruction = (obj, room)
        delivery = {k: opts[k] for k in ("start", "continue", "tour", "time_limit_s") if k in opts}
        teleport = None
        if cont and opts.get("start") is not None:  # the objects and the clock stay, the robot is put there
            teleport = self._start_pose(delivery.pop("start"))
        if not tour:
            delivery["goal"] = self._room_place(room)
        super().initialize_episode(rng, delivery, seeded)
        self._apply_objects()
        if teleport is not None or not cont or self.changed != "none":
            self._frame = self.sim.set_pose(*(teleport or self._frame.pose))
        self.trajectory = [self._frame.pose[:2]]
        self.start_pose = self._frame.pose
        self.fetch_outcome = ""
        self.declared_error_m: float | None = None
        self.declared_xy: tuple[float, float] | None = None   # the declared position, world frame (scoring)
        self.fetch_shortest_m = self._shortest_to_goal()

    def _room_place(self, room: str) -> str:
        for n in self.place_names:
            p = self.plan.place(n)
            if self.plan.room_at(p.x, p.y) == room:
                return n
        return self.place_names[0]

    def _shortest_to_goal(self) -> float:
        """Geodesic metres from the start to the object (removed: to the named room's place)."""
        obj, room = self.instruction
        if self.present(obj) and self.object_room(obj) == room:
            target = _free_point(self.grid, self._poses[obj][:2])
        else:
            p = self.plan.place(self._room_place(room))
            target = (p.x, p.y)
        x, y, _ = self.start_pose
        return float(GeodesicField(self.grid, target)(x, y))

    # -- stepping ------------------------------------------------------------------------------
    def _parse_fetch(self, action: Any) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
        keys = {"motion", "ptz", "declare", "position"}
        if not isinstance(action, Mapping) or set(action) != keys:
            raise TaskError("action must be a dict of motion (v, omega), ptz (pan deg, tilt deg, zoom), declare "
                            "(0 none, 1 here, 2 absent), position (x, y m, robot frame)", field="action",
                            value=sorted(action) if isinstance(action, Mapping) else type(action).__name__)
        out = []
        for key, n in (("motion", 2), ("ptz", 3), ("position", 2)):
            try:
                a = np.asarray(action[key], dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise TaskError(f"must be {n} finite numbers", field=f"action.{key}", value=repr(action[key])) from None
            if a.shape != (n,) or not np.isfinite(a).all():
                raise TaskError(f"must be {n} finite numbers", field=f"action.{key}", value=np.asarray(action[key]).tolist())
            out.append(a)
        motion, ptz, position = out
        bad = (ptz < self.ptz_low - 1e-4) | (ptz > self.ptz_high + 1e-4)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            axis = ("pan_deg", "tilt_deg", "zoom")[k]
            raise TaskError(f"PTZ target out of range [{self.ptz_low[k]:g}, {self.ptz_high[k]:g}]",
                            field=f"action.ptz.{axis}", value=float(ptz[k]))
        d = np.asarray(action["declare"])
        if d.shape != () or d.dtype.kind not in "biu" or not 0 <= int(d) < len(DECLARATIONS):
            raise TaskError("must be 0 (none), 1 (here) or 2 (absent)", field="action.declare",
                            value=d.tolist() if d.dtype.kind in "biufc" else repr(action["declare"]))
        return motion, ptz, int(d), position

    def before_step(self, action: Any) -> None:
        motion, ptz, declare, position = self._parse_fetch(action)
        self.sim.ptz_command(float(ptz[0]), float(ptz[1]), float(ptz[2]))
        super().before_step({"motion": motion, "deliver": 0})
        fc = self.fetch_config
        reward = -fc.time_cost_per_s * self._frame.dt
        if declare and self.tour_plan is not None:
            self.fetch_outcome = "tour_done"
        elif declare:
            self._judge_fetch(DECLARATIONS[declare], position)
            reward += fc.success_bonus if self.fetch_outcome == "success" else -fc.false_penalty
        elif self.elapsed_s >= self.episode_config.time_limit_s - 1e-9:
            self.fetch_outcome = "timed_out"
        self._fetch_reward = float(reward)

    def _judge_fetch(self, declared: str, position: np.ndarray) -> None:
        """Judge a declaration from ground truth (see the module docstring)."""
        obj, room = self.instruction
        here = self.present(obj) and self.object_room(obj) == room
        if declared == "absent":
            self.fetch_outcome = "success" if not here else "object_present"
            return
        if not here:
            self.fetch_outcome = "object_absent"
            return
        x, y, th = self._frame.pose
        wx = x + math.cos(th) * position[0] - math.sin(th) * position[1]
        wy = y + math.sin(th) * position[0] + math.cos(th) * position[1]
        ox, oy = self._poses[obj][:2]
        self.declared_xy = (float(wx), float(wy))
        self.declared_error_m = float(math.hypot(wx - ox, wy - oy))
        if self.plan.room_at(x, y) != room:
            self.fetch_outcome = "wrong_room"
        elif self.declared_error_m > self.fetch_config.success_radius_m:
            self.fetch_outcome = "wrong_position"
        elif not self.in_view(obj):
            self.fetch_outcome = "not_in_view"
        else:
            self.fetch_outcome = "success"

    def camera_offset(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Ground truth: the object's centre from the PTZ camera now, in the world's axes and in
        the camera's (x right, y up, looking along -z)."""
        from sim.sensors import PTZ

        m, d = self.sim.model, self.sim.data
        self.sim.sensors.prepare(d)
        cam = m.camera(PTZ).id
        x, y, z, _ = self._poses[name]
        rel = np.array([x, y, z + self._heights.get(name, 0.1) / 2]) - d.cam_xpos[cam]
        return rel, d.cam_xmat[cam].reshape(3, 3).T @ rel

    def in_view(self, name: str) -> bool:
        """Ground truth: the object's centre is inside the PTZ frame now and no geometry hides it."""
        import mujoco

        from sim.sensors import PTZ

        if not self.present(name):
            return False
        m, d = self.sim.model, self.sim.data
        cam = m.camera(PTZ).id
        rel, local = self.camera_offset(name)
        if local[2] >= 0:
            return False
        ptz = self.sim_config.sensors.ptz
        tan_v = math.tan(math.radians(m.cam_fovy[cam]) / 2)
        tan_h = tan_v * ptz.width / ptz.height
        if abs(local[0] / -local[2]) > tan_h or abs(local[1] / -local[2]) > tan_v:
            return False
        dist = float(np.linalg.norm(rel))
        geom = np.zeros(1, np.int32)
        hit = mujoco.mj_ray(m, d, d.cam_xpos[cam].copy(), rel / dist, None, 1, int(m.cam_bodyid[cam]), geom)
        if hit < 0 or hit >= dist - 0.05:
            return True
        return int(m.geom_bodyid[geom[0]]) == int(m.body(f"object:{name}").id)

    # -- what the agent sees -----------------------------------------------------------------
    def get_observation(self) -> dict[str, Any]:
        obs = super().get_observation()
        obs.pop("goal")
        s = self.sim.sensors.ptz.state
        obs["ptz_state"] = np.clip(np.array([s.pan, s.tilt, s.zoom, float(s.moving)], np.float32),
                                   self.observation_space["ptz_state"].low, self.observation_space["ptz_state"].high)
        obj, room = self.instruction
        obs["instruction"] = {"object": self.object_names.index(obj), "room": self.room_names.index(room)}
        return obs

    def get_reward(self) -> float:
        return self._fetch_reward

    def get_termination(self) -> tuple[bool, bool]:
        terminated = self.fetch_outcome in JUDGED or self.fetch_outcome == "tour_done"
        truncated = (not terminated) and self.elapsed_s >= self.episode_config.time_limit_s - 1e-9
        return terminated, truncated

    def get_info(self) -> dict[str, Any]:
        base = super().get_info()
        obj, room = self.instruction
        info: dict[str, Any] = {k: base[k] for k in ("pose", "t", "elapsed_s", "path_length", "collision", "collisions")}
        info.update({
            "object": obj, "room": room, "changed": self.changed,
            "object_present": self.present(obj), "object_room": self.object_room(obj),
            "object_xy": np.array(self._poses[obj][:2]), "robot_room": self.plan.room_at(*self._frame.pose[:2]),
            "shortest_path": self.fetch_shortest_m,
            "success": self.fetch_outcome == "success", "outcome": self.fetch_outcome,
            "declared_error_m": self.declared_error_m,
            "declared_xy": None if self.declared_xy is None else np.array(self.declared_xy),
        })
        if self.tour_plan is not None:
            g = base["guide_action"]
            s = self.sim.sensors.ptz.state
            info["guide_action"] = {"motion": g["motion"], "ptz": np.array([s.target_pan, s.target_tilt, s.target_zoom], np.float32),
                                    "declare": int(g["deliver"]), "position": np.zeros(2, np.float32)}
            info["tour_place"] = base["tour_place"]
            p = base["tour_place"]
            info["tour_room"] = self.plan.room_at(self.plan.place(p).x, self.plan.place(p).y) if p else ""
            info["tour_done"] = base["tour_done"]
        return info

    def get_metrics(self) -> dict[str, float]:
        from tasks.metrics import spl_terms

        success = self.fetch_outcome == "success"
        judged = self.fetch_outcome in JUDGED
        return {
            "success": float(success),
            "time_s": float(self.elapsed_s),
            "path_length_m": float(self.path_length),
            "shortest_path_m": float(self.fetch_shortest_m),
            "spl": float(spl_terms([success], [self.fetch_shortest_m], [self.path_length])[0]),
            "false_declarations": float(judged and not success),
            "declared": float(judged),
            "timed_out": float(self.fetch_outcome == "timed_out"),
            "absent_episode": float(not (self.present(self.instruction[0])
                                         and self.object_room(self.instruction[0]) == self.instruction[1])),
            "moved": float(self.changed == "move"),
            "declared_error_m": float(self.declared_error_m) if self.declared_error_m is not None else float("nan"),
            "collisions": float(self.collisions),
            "tour": float(self.tour_plan is not None),
        }
