"""The event-driven RatSLAM system: feed odometry and images as they arrive, read the state.

``on_odometry(v, omega, dt)`` runs one pose-cell step (attractor + path integration) and one
experience-map step; ``on_image(image, t)`` runs the local view cells (and, in the camera-only
setting, visual odometry, which then calls ``on_odometry`` itself); ``on_view(...)`` feeds a
view match computed elsewhere. The state is exposed: the active experience and its map pose,
the pose-cell packet, templates, experiences, links, counters and per-stage timings.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from array import array

import numpy as np

from ratslam.config import RatSLAMConfig
from ratslam.errors import InputError
from ratslam.experience_map import ExperienceMap
from ratslam.planning import Planner, Route
from ratslam.pose_cells import PoseCellNetwork

STAGES = ("local_view", "visual_odometry", "pose_cells", "experience_map")


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(value)):
        raise InputError("must be a finite number", field=name, value=value)
    return float(value)


class RatSLAM:
    """Pose cells + local view cells + experience map (+ visual odometry), event driven."""

    def __init__(self, config: RatSLAMConfig | None = None):
        self.config = config or RatSLAMConfig()
        self.pose_cells = PoseCellNetwork(self.config.pose_cells)
        self.experience_map = ExperienceMap(self.config.experience_map, self.pose_cells.shape,
                                            self.config.pose_cells.cell_size_m)
        self.planner = Planner(self.experience_map, self.config.planning)
        self._local_view = None
        self._visual_odometry = None
        self.time = 0.0                       # seconds of odometry integrated
        self.frames = 0                       # images (or views) processed
        self.odometry_events = 0
        self.view_template = -1               # the current view's template (-1 before any view)
        self.view_activation = 0.0
        self.view_angle = 0.0
        self.last_image_time: float | None = None
        # per-frame records as packed arrays (8 bytes a value, not a Python object each: a
        # lifelong run keeps every frame's, and lists of floats cost ~4x the memory)
        self.frame_times = array("d")         # per frame: time stamp
        self.frame_experiences = array("q")   # per frame: active experience after the frame
        self._frame_offsets = array("d")      # per frame: odometry since it (x, y, theta), flat
        self.visual_odometry_samples: list[tuple[float, float, float]] = []  # (t, v, omega) from images
        self._stage_ms = {s: array("d") for s in STAGES}   # per frame, per stage (ms)
        self._pending_ms = dict.fromkeys(STAGES, 0.0)

    # ------------------------------------------------------------------ components (lazy)
    @property
    def local_view(self):
        if self._local_view is None:
            from ratslam.local_view import LocalViewCells

            self._local_view = LocalViewCells(self.config.local_view)
        return self._local_view

    @property
    def visual_odometry(self):
        if self._visual_odometry is None:
            from ratslam.visual_odometry import VisualOdometry

            self._visual_odometry = VisualOdometry(self.config.visual_odometry)
        return self._visual_odometry

    # ------------------------------------------------------------------ events
    def on_odometry(self, v: float, omega: float, dt: float) -> None:
        """Wheel (or visual) odometry: forward speed (m/s), turn rate (rad/s), over dt (s)."""
        v, omega, dt = _finite("v", v), _finite("omega", omega), _finite("dt", dt)
        if dt < 0 or dt > self.config.system.max_odometry_dt:
            raise InputError(f"must be in [0, {self.config.system.max_odometry_dt}] s", field="dt", value=dt)
        t0 = _time.perf_counter()
        self.pose_cells.step(v, omega, dt)
        t1 = _time.perf_counter()
        self.experience_map.integrate(v, omega, dt)
        self.time += dt
        self.odometry_events += 1
        self._map_step()
        t2 = _time.perf_counter()
        self._pending_ms["pose_cells"] += (t1 - t0) * 1e3
        self._pending_ms["experience_map"] += (t2 - t1) * 1e3

    def on_view(self, template_id: int, relative_angle: float = 0.0, activation: float = 1.0,
                t: float | None = None, margin: float = math.nan) -> int:
        """A view match (from :class:`LocalViewCells` or elsewhere): inject and learn (eqs. 2-3).

        ``margin``: how far the match stands above other stretches' templates (ViewMatch.margin;
        used by the experience map's view-anchored re-entry). Counts as one frame; returns the
        active experience after it.
        """
        if isinstance(template_id, bool) or not isinstance(template_id, (int, np.integer)) or template_id < 0:
            raise InputError("must be an integer >= 0", field="template_id", value=template_id)
        relative_angle = _finite("relative_angle", relative_angle)
        activation = _finite("activation", activation)
        if isinstance(margin, bool) or not isinstance(margin, (int, float, np.integer, np.floating)):
            raise InputError("must be a number (nan: unknown)", field="margin", value=margin)
        t0 = _time.perf_counter()
        self.pose_cells.on_view(int(template_id), activation, relative_angle)
        t1 = _time.perf_counter()
        self.view_template, self.view_activation, self.view_angle = int(template_id), activation, relative_angle
        self.experience_map.note_view(self.view_template, self.time, activation, float(margin), relative_angle)
        self._map_step()
        t2 = _time.perf_counter()
        self._pending_ms["pose_cells"] += (t1 - t0) * 1e3
        self._pending_ms["experience_map"] += (t2 - t1) * 1e3
        self._end_frame(self.time if t is None else _finite("t", t))
        return self.experience_map.current

    def on_image(self, image: np.ndarray, t: float):
        """A camera image at time ``t`` (s). With ``system.odometry == "visual"`` the image also
        drives path integration. Returns the local view's match."""
        t = _finite("t", t)
        if not isinstance(image, np.ndarray) or image.ndim not in (2, 3) or image.size == 0:
            raise InputError("must be a 2-D or 3-D numpy array", field="image",
                             value=getattr(image, "shape", type(image).__name__))
        t0 = _time.perf_counter()
        match = self.local_view.on_image(image, learn=self.experience_map.accepts_new_view())
        t1 = _time.perf_counter()
        self._pending_ms["local_view"] += (t1 - t0) * 1e3
        if self.config.system.odometry == "visual":
            dt = 0.0 if self.last_image_time is None else t - self.last_image_time
            if dt < 0:
                raise InputError("image times must not go backwards", field="t", value=t)
            if dt > 0:
                t2 = _time.perf_counter()
                v, omega = self.visual_odometry.on_image(image, dt)
                self._pending_ms["visual_odometry"] += (_time.perf_counter() - t2) * 1e3
                if self.config.system.record_frames:
                    self.visual_odometry_samples.append((t, float(v), float(omega)))
                self.on_odometry(v, omega, min(dt, self.config.system.max_odometry_dt))
            else:
                t2 = _time.perf_counter()
                self.visual_odometry.on_image(image, 1.0)   # first frame: sets the reference
                self._pending_ms["visual_odometry"] += (_time.perf_counter() - t2) * 1e3
        self.last_image_time = t
        if match.template_id < 0:
            # a featureless view, or a new one the map had no room for (max_views): nothing to
            # inject or learn; the map has stepped on the odometry with the last view, and the
            # frame counts
            self._end_frame(t)
            return match
        self.on_view(match.template_id, match.relative_angle, match.activation, t, match.margin)
        return match

    def relocalise(self, experience: int, offset) -> None:
        """Another sensor (a laser scan match) places the robot at ``offset`` (x m, y m, theta
        rad) in ``experience``'s frame: the experience map continues from there without a
        link, and the pose-cell activity moves to that place's cells (a look-alike view had
        put both elsewhere)."""
        em = self.experience_map
        em.relocate(experience, offset)
        self.pose_cells.reset(*em.cell_near(int(experience), offset))

    def _map_step(self) -> None:
        if self.view_template >= 0:
            self.experience_map.update(self.pose_cells.best, self.view_template, self.time,
                                       view_angle=self.view_angle)
            correction = self.experience_map.take_packet_correction()
            if correction is not None:   # a view-anchored loop closure: the packet follows the map
                self.pose_cells.shift(*correction)

    def _end_frame(self, t: float) -> None:
        self.frames += 1
        if not self.config.system.record_frames:
            self._pending_ms = dict.fromkeys(STAGES, 0.0)
            return
        self.frame_times.append(t)
        self.frame_experiences.append(self.experience_map.current)
        self._frame_offsets.extend(self.experience_map.rel.tolist())
        for s in STAGES:
            self._stage_ms[s].append(self._pending_ms[s])
            self._pending_ms[s] = 0.0

    # ------------------------------------------------------------------ state
    @property
    def frame_offsets(self) -> np.ndarray:
        """(frames, 3) the odometry (x m, y m, theta rad) since the active experience at every frame (a copy)."""
        return np.array(self._frame_offsets, dtype=float).reshape(-1, 3)

    @property
    def active_experience(self) -> int:
        return self.experience_map.current

    @property
    def map_pose(self) -> np.ndarray:
        """Map pose (x m, y m, theta rad) of the active experience (zeros before the first)."""
        em = self.experience_map
        return em.poses[em.current].copy() if em.current >= 0 else np.zeros(3)

    def frame_map_poses(self) -> np.ndarray:
        """(frames, 3) the robot's pose in the current (relaxed) map at every frame: the active
        experience's pose now, composed with the odometry the robot had made since entering it."""
        em = self.experience_map
        exps = np.asarray(self.frame_experiences, dtype=np.int64)
        off = np.asarray(self.frame_offsets, dtype=float).reshape(-1, 3)
        out = np.full((exps.size, 3), np.nan)
        ok = exps >= 0
        base = em.poses[exps[ok]]
        c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
        out[ok, 0] = base[:, 0] + c * off[ok, 0] - s * off[ok, 1]
        out[ok, 1] = base[:, 1] + s * off[ok, 0] + c * off[ok, 1]
        out[ok, 2] = np.angle(np.exp(1j * (base[:, 2] + off[ok, 2])))
        return out

    @property
    def robot_map_pose(self) -> np.ndarray:
        """The active experience's pose composed with the odometry since it was entered."""
        return self.experience_map.robot_pose()

    @property
    def packet(self) -> tuple[float, float, float]:
        """Pose-cell peak (x' cells, y' cells, theta' cells)."""
        return self.pose_cells.best

    @property
    def n_templates(self) -> int:
        return self.local_view.n_templates if self._local_view is not None else self.pose_cells.n_templates

    @property
    def n_live_templates(self) -> int:
        """Templates still matched (retired ones, see :meth:`prune_map`, excluded)."""
        return self.local_view.n_live_templates if self._local_view is not None else self.pose_cells.n_templates

    @property
    def n_experiences(self) -> int:
        return self.experience_map.n_experiences

    @property
    def n_links(self) -> int:
        return self.experience_map.n_links

    @property
    def n_loop_closures(self) -> int:
        return len(self.experience_map.loop_closures)

    def counters(self) -> dict[str, int]:
        return {"frames": self.frames, "odometry_events": self.odometry_events, "templates": self.n_templates,
                "templates_live": self.n_live_templates, "templates_retired": self.n_templates - self.n_live_templates,
                "experiences": self.n_experiences, "links": self.n_links, "loop_closures": self.n_loop_closures}

    def stage_ms(self) -> dict[str, np.ndarray]:
        """Per-frame milliseconds by stage (odometry between frames counts toward the next frame)."""
        return {s: np.asarray(v, dtype=float) for s, v in self._stage_ms.items()}

    def frame_ms(self) -> np.ndarray:
        return np.sum([np.asarray(v, dtype=float) for v in self._stage_ms.values()], axis=0) \
            if self.frames else np.zeros(0)

    # ------------------------------------------------------------------ planning
    def temporal_map(self) -> np.ndarray:
        return self.planner.temporal_map()

    def plan_to(self, goal_experience: int) -> Route | None:
        return self.planner.route(goal_experience)

    # ------------------------------------------------------------------ maintenance
    def prune_map(self, radius_m: float | None = None):
        """Merge the experience map down to one experience per ``radius_m`` (default the
        config's ``prune_radius_m``; see :meth:`ExperienceMap.prune`), and renumber the
        per-frame records so that :meth:`frame_map_poses` still gives the same poses. With
        ``system.retire_templates`` (off by default) the local view then retires every template that
        no surviving experience or further view refers to (:meth:`LocalViewCells.retire`: ids
        stay, the template is never matched again). Returns the
        :class:`~ratslam.map_maintenance.PruneResult` (its ``survivor`` remaps experience ids held
        elsewhere; its ``retired_templates``: the templates this prune retired, or without
        retirement those only pruned experiences referred to)."""
        em = self.experience_map
        old_poses = em.poses.copy()
        result = em.prune(radius_m)
        if self.frame_experiences:
            exps = np.asarray(self.frame_experiences, dtype=np.int64)
            off = np.asarray(self.frame_offsets, dtype=float).reshape(-1, 3)
            ok = exps >= 0
            new = np.where(ok, result.survivor[np.maximum(exps, 0)], -1)
            a, b = old_poses[exps[ok]], em.poses[new[ok]]
            # the frame's pose (old experience (+) offset), then in the survivor's frame
            c, s_ = np.cos(a[:, 2]), np.sin(a[:, 2])
            wx, wy = a[:, 0] + c * off[ok, 0] - s_ * off[ok, 1], a[:, 1] + s_ * off[ok, 0] + c * off[ok, 1]
            c, s_ = np.cos(b[:, 2]), np.sin(b[:, 2])
            dx, dy = wx - b[:, 0], wy - b[:, 1]
            off[ok] = np.column_stack([c * dx + s_ * dy, -s_ * dx + c * dy, a[:, 2] + off[ok, 2] - b[:, 2]])
            self.frame_experiences = array("q", new.tolist())
            self._frame_offsets = array("d", off.ravel().tolist())
        if self.config.system.retire_templates and self._local_view is not None:
            retired = self._local_view.retire_unreferenced(em.referenced_templates())
            result = dataclasses.replace(result, retired_templates=retired)
        return result

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, object]:
        """Everything that determines future outputs (see :mod:`ratslam.state_io`)."""
        d: dict[str, object] = {}
        for k, v in self.pose_cells.state_dict().items():
            d[f"pose_cells/{k}"] = v
        for k, v in self.experience_map.state_dict().items():
            d[f"experience_map/{k}"] = v
        if self._local_view is not None:
            for k, v in self._local_view.state_dict().items():
                d[f"local_view/{k}"] = v
        if self._visual_odometry is not None:
            for k, v in self._visual_odometry.state_dict().items():
                d[f"visual_odometry/{k}"] = v
        d["system/time"] = np.array(self.time)
        d["system/frames"] = np.array(self.frames)
        d["system/odometry_events"] = np.array(self.odometry_events)
        d["system/view"] = np.array([self.view_template, self.view_activation, self.view_angle], dtype=float)
        d["system/last_image_time"] = np.array(np.nan if self.last_image_time is None else self.last_image_time)
        d["system/frame_times"] = np.asarray(self.frame_times, dtype=float)
        d["system/frame_experiences"] = np.asarray(self.frame_experiences, dtype=np.int64)
        d["system/frame_offsets"] = np.asarray(self.frame_offsets, dtype=float).reshape(-1, 3)
        d["system/visual_odometry_samples"] = np.asarray(self.visual_odometry_samples, dtype=float).reshape(-1, 3)
        return d

    def load_state_dict(self, d: dict[str, object]) -> None:
        def section(prefix: str) -> dict[str, object]:
            return {k[len(prefix):]: v for k, v in d.items() if k.startswith(prefix)}

        self.pose_cells.load_state_dict(section("pose_cells/"))
        self.experience_map.load_state_dict(section("experience_map/"))
        lv = section("local_view/")
        if lv:
            self.local_view.load_state_dict(lv)
        vo = section("visual_odometry/")
        if vo:
            self.visual_odometry.load_state_dict(vo)
        self.time = float(np.asarray(d["system/time"]))
        self.frames = int(np.asarray(d["system/frames"]))
        self.odometry_events = int(np.asarray(d["system/odometry_events"]))
        view = np.asarray(d["system/view"], dtype=float)
        self.view_template, self.view_activation, self.view_angle = int(view[0]), float(view[1]), float(view[2])
        lit = float(np.asarray(d["system/last_image_time"]))
        self.last_image_time = None if math.isnan(lit) else lit
        self.frame_times = array("d", np.asarray(d["system/frame_times"], dtype=float).ravel().tolist())
        self.frame_experiences = array("q", np.asarray(d["system/frame_experiences"], dtype=np.int64).ravel().tolist())
        offsets = np.asarray(d["system/frame_offsets"], dtype=float)
        if offsets.shape != (len(self.frame_times), 3):
            raise ValueError(f"frame offsets have shape {offsets.shape}")
        self._frame_offsets = array("d", offsets.ravel().tolist())
        self.visual_odometry_samples = [tuple(float(v) for v in row)
                                        for row in np.asarray(d["system/visual_odometry_samples"])]
        if not self.config.system.record_frames:
            # a robot that keeps no frame records drops any the state carried
            self.frame_times, self.frame_experiences, self._frame_offsets = array("d"), array("q"), array("d")
            self.visual_odometry_samples = []
            self._stage_ms = {s: array("d") for s in STAGES}
            return
        if len(self.frame_times) != self.frames or len(self.frame_experiences) != self.frames \
                or len(self._frame_offsets) != 3 * self.frames:
            raise ValueError("frame records do not match the frame count (saved with system.record_frames off?)")
        self._stage_ms = {s: array("d", bytes(8 * self.frames)) for s in STAGES}
