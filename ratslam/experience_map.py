"""The experience map: experiences {P, V, p}, links, relaxation and adaptation (paper 001 eqs. 4-8).

An experience joins a pose-cell location P (x', y', theta' in cells), a view template V and a
map pose p = (x, y, theta) in the map's own metric-ish frame. An experience is active when
the pose-cell peak lies in its activation zone (RatChat eqs. 3-5) and its template is the
current view (eq. 6). A link stores the odometric transition from its source (distance,
heading and facing relative to the source's map pose), the time taken, the behaviour used and
a traversability confidence. Relaxation (eq. 8) moves all experiences at once, vectorised over
links; a link that fails to be traversed loses confidence and is removed below a minimum.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ratslam.config import ExperienceMapConfig
from ratslam.errors import InputError

if TYPE_CHECKING:  # imported by prune() when called (it pulls in scipy)
    from ratslam.map_maintenance import PruneResult


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi if isinstance(a, np.ndarray) else \
        (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class LoopClosure:
    """A link made to an experience that already existed (the robot recognised a place)."""

    time: float
    source: int
    target: int


class _Growable:
    """Column arrays with amortised O(1) append (capacity doubling)."""

    def __init__(self, columns: dict[str, tuple[np.dtype, tuple[int, ...]]]):
        self._cols = {name: np.zeros((16,) + shape, dtype=dt) for name, (dt, shape) in columns.items()}
        self.n = 0

    def append(self, **values) -> int:
        if self.n == next(iter(self._cols.values())).shape[0]:
            for name, arr in self._cols.items():
                grown = np.zeros((arr.shape[0] * 2,) + arr.shape[1:], dtype=arr.dtype)
                grown[: self.n] = arr[: self.n]
                self._cols[name] = grown
        for name, v in values.items():
            self._cols[name][self.n] = v
        self.n += 1
        return self.n - 1

    def __getitem__(self, name: str) -> np.ndarray:
        return self._cols[name][: self.n]

    def state(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}{name}": arr[: self.n].copy() for name, arr in self._cols.items()}

    def load(self, prefix: str, d: dict[str, np.ndarray]) -> None:
        n = None
        for name, arr in self._cols.items():
            v = np.asarray(d[f"{prefix}{name}"], dtype=arr.dtype)
            if v.shape[1:] != arr.shape[1:] or (n is not None and v.shape[0] != n):
                raise ValueError(f"{prefix}{name} has shape {v.shape}")
            n = v.shape[0]
        cap = max(16, 1 << max(0, (n - 1)).bit_length())
        for name, arr in self._cols.items():
            grown = np.zeros((cap,) + arr.shape[1:], dtype=arr.dtype)
            grown[:n] = d[f"{prefix}{name}"]
            self._cols[name] = grown
        self.n = n


def _latest_first(seen: np.ndarray) -> np.ndarray:
    """Rows by when they were last seen, latest first (of equal times, the later row first)."""
    n = seen.size
    return np.lexsort((-np.arange(n), -seen))


def _within_budget(own: np.ndarray, alias_template: np.ndarray, alias_seen: np.ndarray, budget: int) -> np.ndarray:
    """Which further views to keep so that the map refers to at most ``budget`` templates: the
    views seen longest ago go first (own views always stay; a template that several views
    share retires only with the last of them). Returns a bool mask over the further views."""
    keep = np.ones(alias_template.size, dtype=bool)
    refs = Counter(own.tolist())
    refs.update(alias_template.tolist())
    excess = len(refs) - int(budget)
    for row in _latest_first(alias_seen)[::-1]:      # oldest first
        if excess <= 0:
            break
        t = int(alias_template[row])
        keep[row] = False
        refs[t] -= 1
        if refs[t] == 0:
            excess -= 1
    return keep


class ExperienceMap:
    """Experiences and links, updated every frame from the pose-cell peak and the current view."""

    def __init__(self, config: ExperienceMapConfig | None = None,
                 pose_shape: tuple[int, int, int] = (30, 30, 36), cell_size_m: float = 0.25):
        self.config = config or ExperienceMapConfig()
        self.pose_shape = tuple(int(n) for n in pose_shape)
        self._shape_f = np.array(self.pose_shape, dtype=np.float64)
        self.cell_size_m = float(cell_size_m)
        self._exp = _Growable({
            "pose": (np.float64, (3,)),      # map x, y (m), theta (rad)
            "cell": (np.float64, (3,)),      # pose-cell x', y', theta' (cells)
            "template": (np.int64, ()),
            "time": (np.float64, ()),
            "view_angle": (np.float64, ()),  # the view's relative angle when it was made (rad)
        })
        self._link = _Growable({
            "src": (np.int64, ()),
            "dst": (np.int64, ()),
            "d": (np.float64, ()),           # distance (m)
            "heading": (np.float64, ()),     # direction of travel relative to the source's theta
            "facing": (np.float64, ()),      # change of theta from source to destination
            "dt": (np.float64, ()),          # travel time (s), running mean over traversals
            "behaviour": (np.int64, ()),
            "confidence": (np.float64, ()),
            "active": (np.bool_, ()),
            "time": (np.float64, ()),        # when the link was made
        })
        self._by_template: dict[int, list[int]] = {}
        # further views of experiences (prune_radius_m): a view seen while the robot stayed in
        # or re-entered an experience by map proximity, where the pose cells then were, and the
        # robot's offset in the experience's frame, so that the view re-activates it later
        self._alias = _Growable({
            "template": (np.int64, ()),
            "exp": (np.int64, ()),
            "cell": (np.float64, (3,)),
            "view_angle": (np.float64, ()),
            "rel": (np.float64, (3,)),
            "seen": (np.float64, ()),        # map time the view was last the frame's match (made: then)
        })
        self._alias_by_template: dict[int, list[int]] = {}
        self._alias_count: dict[int, int] = {}   # experience -> its further views
        self._link_index: dict[tuple[int, int], int] = {}
        self._adj: list[list[int]] = []      # per experience: the ids of its links (relax_local)
        self._dirty: set[int] = set()        # experiences whose links changed since relax_local converged
        self._dirty_all = False              # every pose may be off its fixed point (solve, load, prune)
        self.current = -1
        self.rel = np.zeros(3)               # odometry since the current experience, in its frame
        self.rel_time = 0.0
        self.rel_reach = 0.0                 # how far a link from the current experience may reach (undriven_link_m)
        self.loop_closures: list[LoopClosure] = []
        self.version = 0                     # bumps when experiences or links change
        self._converged_version = -1         # the version at which relaxation last converged
        self.last_relax_iterations = 0
        self.solves = 0                      # sparse least-squares solves done on loop closures
        self._links_since_solve = 0          # links made since the last solve (solve_every_links)
        self.frozen = 0                      # experiences [0, frozen) keep their poses (see freeze)
        self.unrecognised_m = 0.0            # odometry (m) since the robot last entered an experience it had made before
        self.anchored_closures = 0           # loop closures placed on the view (closure_anchor_distance_m)
        self.proximity_links = 0             # links made by map proximity (prune_radius_m)
        self.pruned = 0                      # experiences merged away by prune()
        self._packet_correction: tuple[float, ...] | None = None
        self.odometer_m = 0.0                # odometry driven in all (m)
        self.reentries = 0                   # view-anchored re-entries (reentry_frames)
        self.refused_closures = 0            # loop closures refused as beyond odometry's drift (closure_drift_fraction)
        self.undriven_links = 0              # links not made as longer than the drive (undriven_link_m)
        self._reentry: list[tuple[int, float]] = []   # the last frames' (candidate, odometer)
        self._pending_reentry: tuple[int, float] | None = None

    # ------------------------------------------------------------------ views of the state
    @property
    def n_experiences(self) -> int:
        return self._exp.n

    @property
    def n_links(self) -> int:
        return int(np.count_nonzero(self._link["active"]))

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) map poses x, y (m), theta (rad); a view, do not modify."""
        return self._exp["pose"]

    @property
    def cells(self) -> np.ndarray:
        return self._exp["cell"]

    @property
    def templates(self) -> np.ndarray:
        return self._exp["template"]

    @property
    def experience_times(self) -> np.ndarray:
        return self._exp["time"]

    def links(self) -> dict[str, np.ndarray]:
        """Active links as column arrays (src, dst, d, heading, facing, dt, behaviour, confidence, time)."""
        act = self._link["active"]
        return {k: self._link[k][act] for k in ("src", "dst", "d", "heading", "facing", "dt",
                                                 "behaviour", "confidence", "time")}

    def link_columns(self, *names: str) -> dict[str, np.ndarray]:
        """Only the named columns of the active links (cheaper than :meth:`links` for a planner)."""
        act = self._link["active"]
        return {k: self._link[k][act] for k in names}

    def robot_pose(self) -> np.ndarray:
        """The robot's map pose: the active experience composed with the odometry since it."""
        if self.current < 0:
            return self.rel.copy()
        x, y, th = self._exp["pose"][self.current]
        c, s = math.cos(th), math.sin(th)
        return np.array([x + c * self.rel[0] - s * self.rel[1], y + s * self.rel[0] + c * self.rel[1],
                         float(wrap_angle(th + self.rel[2]))])

    # ------------------------------------------------------------------ odometry
    def integrate(self, v: float, omega: float, dt: float) -> None:
        """Accumulate odometry relative to the current experience (midpoint rule)."""
        mid = self.rel[2] + 0.5 * omega * dt
        self.rel[0] += v * dt * math.cos(mid)
        self.rel[1] += v * dt * math.sin(mid)
        self.rel[2] += omega * dt
        self.rel_time += dt
        self.rel_reach += abs(v * dt)
        self.unrecognised_m += abs(v * dt)
        self.odometer_m += abs(v * dt)

    # ------------------------------------------------------------------ matching
    def activation(self, cell: tuple[float, float, float], template_id: int,
                   view_angle: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """RatChat eqs. 3-6: (experience ids of this template, their activation E; 0 outside the zone).

        ``view_angle`` (rad): the view's rotation relative to the template; with
        ``zone_view_rotation`` each experience's theta' zone turns by how much the view has
        rotated since that experience was made. With ``prune_radius_m`` an experience may also
        be active through a further view of it (its zone then centred where that view was seen).
        """
        ids, e, _ = self._activation(cell, template_id, view_angle)
        return ids, e

    def _activation(self, cell, template_id: int, view_angle: float):
        """(experience ids, activations, alias rows (-1: the experience's own view)) of a view."""
        t = int(template_id)
        ids = np.asarray(self._by_template.get(t, ()), dtype=np.int64)
        cells = self._exp["cell"][ids]
        angles = self._exp["view_angle"][ids]
        rows = None
        alias = self._alias_by_template.get(t)
        if alias:
            a = np.asarray(alias, dtype=np.int64)
            rows = np.r_[np.full(ids.size, -1, dtype=np.int64), a]
            ids = np.r_[ids, self._alias["exp"][a]]
            cells = np.concatenate([cells, self._alias["cell"][a]])
            angles = np.r_[angles, self._alias["view_angle"][a]]
        if ids.size == 0:
            return ids, np.zeros(0), rows
        c = self.config
        nt = self.pose_shape[2]
        if c.zone_view_rotation:
            turn = (view_angle - angles) * (nt / (2.0 * math.pi))
            d = np.column_stack([np.abs(cells[:, 0] - cell[0]), np.abs(cells[:, 1] - cell[1]),
                                 np.abs((cells[:, 2] + turn - cell[2]) % nt)])
        else:
            d = np.abs(cells - np.asarray(cell, dtype=np.float64))   # the same per-axis differences, at once
        d = np.minimum(d, self._shape_f - d)
        rr = np.hypot(d[:, 0], d[:, 1]) / c.zone_radius_cells
        tr = d[:, 2] / c.zone_theta_cells
        e = np.where((rr <= 1.0) & (tr <= 1.0), 2.0 - rr - tr, 0.0)
        return ids, e, rows

    def _add_alias(self, template_id: int, exp: int, cell, view_angle: float, rel: np.ndarray,
                   time: float) -> None:
        """Remember view ``template_id`` (seen at pose cell ``cell``, the robot at ``rel`` in the
        experience's frame, at map time ``time``) as a further view of experience ``exp``, once per
        view and experience."""
        t = int(template_id)
        if exp in self._by_template.get(t, ()):
            return
        if 0 < self.config.max_views <= self.n_views(exp):
            return                     # it has all the views it may have (a known view seen there again)
        rows = self._alias_by_template.setdefault(t, [])
        if any(int(self._alias["exp"][r]) == exp for r in rows):
            return
        rows.append(self._alias.append(template=t, exp=exp, cell=np.asarray(cell, dtype=float),
                                       view_angle=view_angle if self.config.zone_view_rotation else 0.0,
                                       rel=np.asarray(rel, dtype=float), seen=time))
        self._alias_count[int(exp)] = self._alias_count.get(int(exp), 0) + 1

    def n_views(self, exp: int) -> int:
        """How many views experience ``exp`` has: its own and its further views."""
        return 1 + self._alias_count.get(int(exp), 0)

    def accepts_new_view(self) -> bool:
        """Whether a view that matches no template should be learnt now (``max_views``): False
        only where the experience the robot would stay in or move to (within ``prune_radius_m``,
        as :meth:`update` finds it) already has ``max_views`` views."""
        c = self.config
        if c.max_views <= 0 or self.current < 0:
            return True
        near = self._near(self.robot_pose())
        return near < 0 or self.n_views(near) < c.max_views

    # ------------------------------------------------------------------ growth
    def _add_experience(self, pose: np.ndarray, cell: tuple[float, float, float], template_id: int,
                        time: float, view_angle: float = 0.0) -> int:
        i = self._exp.append(pose=pose, cell=np.asarray(cell, dtype=float), template=int(template_id), time=time,
                             view_angle=view_angle if self.config.zone_view_rotation else 0.0)
        self._by_template.setdefault(int(template_id), []).append(i)
        self._adj.append([])
        self.version += 1
        return i

    def _zone_offset(self, cell: tuple[float, float, float], target: int,
                     centre: np.ndarray | None = None) -> np.ndarray:
        """Where the robot is relative to experience ``target`` when its zone becomes active:
        the pose-cell peak's offset from the target's cells (or from ``centre``, a further
        view's cells), in metres and radians in the target's own frame (zero when the
        correction is off)."""
        if not self.config.zone_offset_correction:
            return np.zeros(3)
        centre = self._exp["cell"][target] if centre is None else centre
        n = np.array(self.pose_shape, dtype=float)
        d = (np.asarray(cell, dtype=float) - centre + n / 2) % n - n / 2
        th_cell = 2.0 * math.pi / self.pose_shape[2]
        th_t = centre[2] * th_cell
        c, s = math.cos(th_t), math.sin(th_t)
        dx, dy = d[0] * self.cell_size_m, d[1] * self.cell_size_m
        return np.array([c * dx + s * dy, -s * dx + c * dy, d[2] * th_cell])

    @staticmethod
    def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """a (+) b for planar poses (x, y, theta)."""
        c, s = math.cos(a[2]), math.sin(a[2])
        return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])

    @staticmethod
    def _compose_inverse(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """a (+) inverse(b) for planar poses (x, y, theta)."""
        th = a[2] - b[2]
        c, s = math.cos(th), math.sin(th)
        return np.array([a[0] - (c * b[0] - s * b[1]), a[1] - (s * b[0] + c * b[1]), th])

    def _add_link(self, src: int, dst: int, time: float, behaviour: int,
                  transition: np.ndarray | None = None) -> int:
        t = self.rel if transition is None else transition
        d = float(math.hypot(t[0], t[1]))
        heading = float(math.atan2(t[1], t[0])) if d > 0 else 0.0
        k = self._link.append(src=src, dst=dst, d=d, heading=heading, facing=float(wrap_angle(t[2])),
                              dt=self.rel_time, behaviour=int(behaviour), confidence=1.0, active=True, time=time)
        self._link_index[(src, dst)] = k
        self._adj[src].append(k)
        self._adj[dst].append(k)
        self._dirty.update((src, dst))
        self.version += 1
        self._links_since_solve += 1
        return k

    def find_link(self, a: int, b: int) -> int:
        """Index of an active link a->b or b->a, or -1."""
        for key in ((a, b), (b, a)):
            k = self._link_index.get(key, -1)
            if k >= 0 and self._link["active"][k]:
                return k
        return -1

    def note_view(self, template_id: int, time: float, activation: float, margin: float,
                  view_angle: float = 0.0) -> None:
        """One frame's view (once a frame, before :meth:`update`): the further views of template
        ``template_id`` were seen now (a prune keeps the views seen last; ``max_templates``). For
        the view-anchored re-entry (``reentry_frames``): remember the experience it points at when
        the match is strong, unambiguous and old; after enough consistent frames the next update
        re-enters it."""
        rows = self._alias_by_template.get(int(template_id))
        if rows:
            self._alias["seen"][rows] = time
        c = self.config
        if c.reentry_frames <= 0:
            return
        ids = list(self._by_template.get(int(template_id), ()))
        ids += [int(self._alias["exp"][r]) for r in self._alias_by_template.get(int(template_id), ())]
        times = self._exp["time"]
        old = [i for i in ids if times[i] <= time - c.reentry_min_age_s]
        if not old or not activation >= c.reentry_min_activation or not margin >= c.reentry_min_margin:
            self._reentry.clear()
            return
        self._reentry.append((max(old), self.odometer_m))
        del self._reentry[:-c.reentry_frames]
        if len(self._reentry) < c.reentry_frames:
            return
        xy = self._exp["pose"][[e for e, _ in self._reentry], :2]
        step = np.hypot(*np.diff(xy, axis=0).T)
        driven = np.diff([o for _, o in self._reentry])
        if np.all(step <= driven + c.reentry_tolerance_m):
            self._pending_reentry = (self._reentry[-1][0], float(view_angle))

    def _reenter(self, cell, ids: np.ndarray, e: np.ndarray, time: float, behaviour: int) -> bool:
        """The pending view-anchored re-entry, unless its experience is active or in the zone."""
        target, view_angle = self._pending_reentry
        self._pending_reentry = None
        if target == self.current or np.any((ids == target) & (e > 0.0)):
            return False
        nt = self.pose_shape[2]
        turn = float(wrap_angle(view_angle - self._exp["view_angle"][target]))
        n = self._shape_f
        want = self._exp["cell"][target] + np.array([0.0, 0.0, turn * nt / (2.0 * math.pi)])
        d = (want - np.asarray(cell, dtype=float) + n / 2) % n - n / 2
        self._packet_correction = (float(d[0]), float(d[1]), float(d[2]))
        self.reentries += 1
        self._reentry.clear()
        self._recognised(target, np.array([0.0, 0.0, turn]), time, behaviour)
        return True

    def update(self, cell: tuple[float, float, float], template_id: int, time: float,
               behaviour: int = 0, view_angle: float = 0.0) -> int:
        """One map step for the current pose-cell peak ``cell`` and view ``template_id`` (seen
        rotated by ``view_angle`` rad from the template; used with ``zone_view_rotation``).

        Creates an experience when none is active (eq. 7), links the previous one to it, closes
        a loop when an existing unlinked experience becomes active, then relaxes (eq. 8).
        Returns the active experience.
        """
        if template_id < 0:
            raise InputError("template id must be >= 0", field="template_id", value=template_id)
        ids, e, rows = self._activation(cell, template_id, view_angle)
        if self._pending_reentry is not None and self._reenter(cell, ids, e, time, behaviour):
            self._relax_if_needed()
            return self.current
        if self.current >= 0 and np.any((ids == self.current) & (e > 0.0)):
            self._relax_if_needed()  # the active experience stays active while the peak is in its zone
            return self.current
        inzone = e > 0.0
        best = int(np.flatnonzero(inzone)[np.argmax(e[inzone])]) if inzone.any() else -1
        match = int(ids[best]) if best >= 0 else -1
        alias = int(rows[best]) if rows is not None and best >= 0 else -1
        if match >= 0 and match != self.current and self._implausible(match):
            match = alias = -1       # refused: the place is new, as far as the map can tell
            self.refused_closures += 1
        near = self._near(self.robot_pose()) if match < 0 and self.current >= 0 else -1
        if near == self.current >= 0:
            # within the density radius of the active experience: it stays active, and this
            # view becomes one of its views
            self._add_alias(template_id, self.current, cell, view_angle, self.rel, time)
        elif near >= 0:
            # the robot is back within the radius of an experience it made before: continue
            # from it (where the map says the robot is in its frame) rather than make another
            if self.find_link(self.current, near) < 0:
                self.proximity_links += 1
            offset = self._in_frame(near, self.robot_pose())
            self._recognised(near, offset, time, behaviour)
            self._add_alias(template_id, near, cell, view_angle, offset, time)
        elif alias >= 0 and match != self.current:
            # a further view of ``match``: the robot is where that view was seen, shifted by the
            # pose-cell peak's offset from where the cells were then
            centre = self._alias["cell"][alias]
            within = self._zone_offset(cell, match, centre)
            if self._anchors(match):      # as below: the view places the robot, the packet follows
                n = np.array(self.pose_shape, dtype=float)
                d = (centre - np.asarray(cell, dtype=float) + n / 2) % n - n / 2
                self._packet_correction = (float(d[0]), float(d[1]))
                within = np.array([0.0, 0.0, within[2]])
                self.anchored_closures += 1
            self._recognised(match, self._compose(self._alias["rel"][alias], within), time, behaviour)
        elif match < 0:
            pose = self.robot_pose() if self.current >= 0 else np.zeros(3)
            new = self._add_experience(pose, cell, template_id, time, view_angle)
            if self.current >= 0 and self._driven(self.rel):
                self._add_link(self.current, new, time, behaviour)
            self._move_to(new)
        elif match != self.current:
            offset = self._zone_offset(cell, match)
            if self.config.view_heading:
                offset[2] = wrap_angle(view_angle - self._exp["view_angle"][match])
            if self._anchors(match):
                # the packet has path-integrated alone for a long way: its offset from the
                # target is mostly drift. The view says the robot is where the target was seen.
                n = np.array(self.pose_shape, dtype=float)
                d = (self._exp["cell"][match] - np.asarray(cell, dtype=float) + n / 2) % n - n / 2
                self._packet_correction = (float(d[0]), float(d[1]))
                offset = np.array([0.0, 0.0, offset[2]])
                self.anchored_closures += 1
            self._recognised(match, offset, time, behaviour)
        self._relax_if_needed()
        return self.current

    def _implausible(self, target: int) -> bool:
        """Whether closing a loop to ``target`` now would move the map further than odometry
        can have drifted (``closure_drift_fraction`` of the shortest way over the links between
        the active experience and it, plus ``closure_drift_floor_m``). False for a link that
        exists, with the check off, or when no way joins the two."""
        c = self.config
        if c.closure_drift_fraction <= 0.0 or self.current < 0 or self.find_link(self.current, target) >= 0:
            return False
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra

        gap = float(np.hypot(*(self._exp["pose"][target, :2] - self.robot_pose()[:2])))
        if gap <= c.closure_drift_floor_m:
            return False
        act = self._link["active"]
        n = self.n_experiences
        # the way is searched no further than the gap it would have to explain
        limit = (gap - c.closure_drift_floor_m) / c.closure_drift_fraction
        graph = coo_matrix((np.maximum(self._link["d"][act], 1e-6), (self._link["src"][act], self._link["dst"][act])),
                           shape=(n, n)).tocsr()
        way = float(dijkstra(graph, directed=False, indices=self.current, limit=limit)[target])
        return math.isfinite(way) and gap > c.closure_drift_fraction * way + c.closure_drift_floor_m

    def _near(self, pose: np.ndarray) -> int:
        """The experience nearest the map position ``pose`` within ``prune_radius_m`` among the
        active experience and those up to two links from it (-1: none, or off). Only the
        graph's neighbourhood: an experience elsewhere that drift has brought near in the map
        is not the same place (a view or a loop closure says when it is)."""
        r = self.config.prune_radius_m
        if r <= 0.0 or self.current < 0:
            return -1
        act = self._link["active"]
        src, dst = self._link["src"], self._link["dst"]
        near = {self.current}
        for _ in range(2):
            ks = [k for i in near for k in self._adj[i] if act[k]]
            near.update(int(x) for x in src[ks])
            near.update(int(x) for x in dst[ks])
        ids = np.fromiter(near, dtype=np.int64)
        xy = self._exp["pose"][ids, :2]
        d2 = (xy[:, 0] - pose[0]) ** 2 + (xy[:, 1] - pose[1]) ** 2
        i = int(np.argmin(d2))
        return int(ids[i]) if d2[i] < r * r else -1

    def _in_frame(self, target: int, pose: np.ndarray) -> np.ndarray:
        """Map pose ``pose`` in experience ``target``'s frame (x, y m, theta rad)."""
        x, y, th = self._exp["pose"][target]
        c, s = math.cos(th), math.sin(th)
        dx, dy = pose[0] - x, pose[1] - y
        return np.array([c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(pose[2] - th))])

    def _anchors(self, target: int) -> bool:
        """Whether a recognition of ``target`` now is a loop closure to anchor on the view."""
        limit = self.config.closure_anchor_distance_m
        return limit > 0.0 and self.current >= 0 and self.unrecognised_m >= limit \
            and self.find_link(self.current, target) < 0

    def take_packet_correction(self) -> tuple[float, ...] | None:
        """(dx, dy) cells, or (dx, dy, dth) after a view-anchored re-entry, the pose-cell packet
        should move to agree with the last anchored closure (once; None when there is none)."""
        out, self._packet_correction = self._packet_correction, None
        return out

    def _recognised(self, target: int, offset: np.ndarray, time: float, behaviour: int) -> None:
        """The robot is at ``offset`` in experience ``target``'s frame: count the link from the
        active experience as traversed, or close a loop with a new one; continue from ``target``."""
        if self.current >= 0:
            k = self.find_link(self.current, target)
            if k >= 0:
                self._traversed(k, self.rel_time)
            else:
                transition = self._compose_inverse(self.rel, offset)
                if self._driven(transition, offset):
                    k = self._add_link(self.current, target, time, behaviour, transition)
                    self.loop_closures.append(LoopClosure(float(time), self.current, target))
                    if self.config.solve_on_closure and self._link_error(k) > self.config.solve_min_error_m:
                        self.solve()
        self._move_to(target)
        self.rel[:] = offset
        self.rel_reach = float(math.hypot(offset[0], offset[1]))  # a view placed it there: a link may reach back
        self.unrecognised_m = 0.0

    def _driven(self, transition: np.ndarray, offset: np.ndarray | None = None) -> bool:
        """Whether a link from the active experience spanning ``transition`` can have been
        driven: no longer than ``rel_reach`` (the odometry since the experience, plus where a
        view placed the robot in it) plus the robot's ``offset`` in the far experience plus
        ``undriven_link_m``. Counts the links refused (``undriven_links``)."""
        slack = self.config.undriven_link_m
        if slack <= 0.0:
            return True
        reach = self.rel_reach + (0.0 if offset is None else float(math.hypot(offset[0], offset[1]))) + slack
        if float(math.hypot(transition[0], transition[1])) <= reach:
            return True
        self.undriven_links += 1
        return False

    def close_loop(self, target: int, offset, time: float, behaviour: int = 0) -> int:
        """Another sensor (a laser scan match, say) recognised experience ``target`` with the
        robot at ``offset`` (x m, y m, theta rad) in its frame: link the active experience to it
        with the measured transition, as a view recognition would (eq. 8 relaxes the loop), and
        continue from ``target``. Returns the active experience."""
        if not (isinstance(target, (int, np.integer)) and 0 <= int(target) < self.n_experiences):
            raise InputError("no such experience", field="target", value=target)
        offset = np.asarray(offset, dtype=float).reshape(-1)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise InputError("must be three finite numbers (x, y, theta)", field="offset", value=offset.tolist())
        target = int(target)
        if self.current < 0 or target == self.current:
            return self.current
        self._recognised(target, offset, time, behaviour)
        self._relax_if_needed()
        return self.current

    def relocate(self, target: int, offset) -> None:
        """Another sensor places the robot at ``offset`` (x m, y m, theta rad) in experience
        ``target``'s frame: continue from there, with no link (the way from the last
        experience is not known, so nothing is learnt from it)."""
        if not (isinstance(target, (int, np.integer)) and 0 <= int(target) < self.n_experiences):
            raise InputError("no such experience", field="target", value=target)
        offset = np.asarray(offset, dtype=float).reshape(-1)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise InputError("must be three finite numbers (x, y, theta)", field="offset", value=offset.tolist())
        self._move_to(int(target))
        self.rel[:] = offset
        self.unrecognised_m = 0.0

    def cell_near(self, target: int, offset) -> tuple[float, float, float]:
        """The pose cell (x', y', theta' cells) of a robot at ``offset`` in experience
        ``target``'s frame: its cells shifted by the offset (the inverse of the zone offset)."""
        n = np.array(self.pose_shape, dtype=float)
        cell = self._exp["cell"][int(target)]
        th_cell = 2.0 * math.pi / self.pose_shape[2]
        th_t = cell[2] * th_cell
        c, s = math.cos(th_t), math.sin(th_t)
        ox, oy, oth = (float(v) for v in offset)
        d = np.array([(c * ox - s * oy) / self.cell_size_m, (s * ox + c * oy) / self.cell_size_m, oth / th_cell])
        return tuple(float(v) for v in (cell + d) % n)

    def drop_link(self, src: int, dst: int) -> bool:
        """Remove the link src<->dst (another sensor showed it false); False when there is none."""
        k = self.find_link(src, dst)
        if k < 0:
            return False
        self._link["active"][k] = False
        self._dirty.update((src, dst))
        self.version += 1
        return True

    def _move_to(self, i: int) -> None:
        self.current = i
        self.rel[:] = 0.0
        self.rel_time = 0.0
        self.rel_reach = 0.0

    def _traversed(self, k: int, dt: float) -> None:
        c = self.config
        self._link["dt"][k] = (1.0 - c.time_average) * self._link["dt"][k] + c.time_average * dt
        conf = self._link["confidence"][k]
        self._link["confidence"][k] = conf + c.link_success_gain * (1.0 - conf)
        self.version += 1

    # ------------------------------------------------------------------ adaptation
    def report_traversal(self, src: int, dst: int, success: bool) -> float:
        """Feedback from navigation on trying link src<->dst; returns its new confidence.

        A failure multiplies the confidence by ``link_failure_factor``; below
        ``link_min_confidence`` the link is removed from the map. A success restores it.
        """
        k = self.find_link(src, dst)
        if k < 0:
            raise InputError("no such link", field="link", value=(src, dst))
        c = self.config
        conf = self._link["confidence"][k]
        conf = conf + c.link_success_gain * (1.0 - conf) if success else conf * c.link_failure_factor
        self._link["confidence"][k] = conf
        if conf < c.link_min_confidence:
            self._link["active"][k] = False
            self._dirty.update((src, dst))
        self.version += 1
        return float(conf)

    # ------------------------------------------------------------------ maintenance (IJRR 2010)
    def prune(self, radius_m: float | None = None) -> "PruneResult":
        """Merge the map down to at most one experience per ``radius_m`` (default
        ``prune_radius_m``) of map distance, oldest first (frozen experiences all survive), and
        re-attach the merged experiences' links to the survivors (see
        :func:`ratslam.map_maintenance.merge_links`: paths are kept, no link between two
        survivors is lost). Experience ids are renumbered: ``result.survivor[old]`` is the new
        id of an old one. The robot keeps its map pose, now relative to its experience's survivor."""
        from ratslam.map_maintenance import PruneResult, density_survivors, merge_links

        r = self.config.prune_radius_m if radius_m is None else float(radius_m)
        if not (math.isfinite(r) and r > 0):
            raise InputError("must be a finite number > 0 (or set prune_radius_m)", field="radius_m", value=radius_m)
        n = self._exp.n
        links = {k: self._link[k][self._link["active"]] for k in ("src", "dst", "d", "heading", "facing", "dt",
                                                                   "behaviour", "confidence", "time")}
        owner = density_survivors(self._exp["pose"][:, :2], r, keep=self.frozen)
        survivors = np.flatnonzero(owner == np.arange(n))
        new_id = np.full(n, -1, dtype=np.int64)
        new_id[survivors] = np.arange(survivors.size)
        survivor = new_id[owner]
        merged, _ = merge_links(self._exp["pose"], owner, links)
        robot = self.robot_pose()
        exp_pose_before = self._exp["pose"].copy()
        old_templates = self.referenced_templates()
        exp_state = {f"exp_{k}": self._exp[k][survivors] for k in self._exp._cols}
        self._exp.load("exp_", exp_state)
        m = merged["src"].size
        link_state = {f"link_{k}": (survivor[v] if k in ("src", "dst") else v) for k, v in merged.items()}
        link_state["link_active"] = np.ones(m, dtype=bool)
        self._link.load("link_", link_state)
        alias = {f"alias_{k}": self._alias[k].copy() for k in self._alias._cols}
        if alias["alias_exp"].size:
            # a pruned experience's views become its survivor's, where the robot then was in its frame
            old_exp = alias["alias_exp"]
            moved = owner[old_exp] != old_exp
            if moved.any():
                from ratslam.map_maintenance import _between, _compose

                src_pose = np.asarray(exp_pose_before)[old_exp[moved]]
                dst_pose = np.asarray(exp_pose_before)[owner[old_exp[moved]]]
                alias["alias_rel"][moved] = _compose(_between(dst_pose, src_pose), alias["alias_rel"][moved])
            alias["alias_exp"] = survivor[old_exp]
            if self.config.max_views > 0:
                # a survivor keeps the further views seen last, as many as max_views allows (the
                # others' templates then retire with the merged experiences' own)
                keep = np.zeros(old_exp.size, dtype=bool)
                room: dict[int, int] = {}
                for row in _latest_first(alias["alias_seen"]):
                    e = int(alias["alias_exp"][row])
                    left = room.get(e, self.config.max_views - 1)
                    if left > 0:
                        keep[row] = True
                        room[e] = left - 1
                alias = {k: v[keep] for k, v in alias.items()}
            if self.config.max_templates > 0:
                keep = _within_budget(self._exp["template"], alias["alias_template"], alias["alias_seen"],
                                      self.config.max_templates)
                alias = {k: v[keep] for k, v in alias.items()}
        self._alias.load("alias_", alias)
        self._rebuild_indexes()
        self._reentry = [(int(survivor[e]), o) for e, o in self._reentry]   # re-entry candidates, renumbered
        if self.current >= 0:
            self.current = int(survivor[self.current])
            self.rel = self._in_frame(self.current, robot)
        self.loop_closures = [LoopClosure(x.time, int(survivor[x.source]), int(survivor[x.target]))
                              for x in self.loop_closures if survivor[x.source] != survivor[x.target]]
        removed = n - survivors.size
        self.pruned += removed
        self.version += 1
        self._converged_version = -1
        self._dirty_all = True
        retired = np.setdiff1d(old_templates, np.r_[self._exp["template"], self._alias["template"]])
        return PruneResult(survivor=survivor, kept=survivors, removed=int(removed), links_before=int(links["src"].size),
                           links_after=int(m), retired_templates=retired)

    def referenced_templates(self) -> np.ndarray:
        """The view templates the map refers to (ascending): every experience's own view and
        every further view (alias) of one."""
        return np.unique(np.r_[self._exp["template"], self._alias["template"]]).astype(np.int64)

    def _rebuild_indexes(self) -> None:
        """The template, link and adjacency indexes from the arrays (after a load or a prune)."""
        self._by_template = {}
        for i, t in enumerate(self._exp["template"].tolist()):
            self._by_template.setdefault(int(t), []).append(i)
        src, dst = self._link["src"].tolist(), self._link["dst"].tolist()
        self._link_index = {(s, t): k for k, (s, t) in enumerate(zip(src, dst))}
        self._alias_by_template = {}
        for r, t in enumerate(self._alias["template"].tolist()):
            self._alias_by_template.setdefault(int(t), []).append(r)
        self._alias_count = dict(Counter(self._alias["exp"].tolist()))
        self._adj = [[] for _ in range(self._exp.n)]
        for k, (s, t) in enumerate(zip(src, dst)):
            self._adj[s].append(k)
            self._adj[t].append(k)
        self._dirty = set()

    # ------------------------------------------------------------------ relaxation (eq. 8)
    def freeze(self, n: int | None = None) -> None:
        """Keep the poses of experiences ``[0, n)`` (all made so far by default) as they are:
        relaxation and loop-closure solves move only the later ones, which are still linked to
        and relaxed against the frozen ones. For a map made metric by another sensor (a
        laser-closed guided tour) that later, noisier links should not bend."""
        n = self._exp.n if n is None else int(n)
        if not 0 <= n <= self._exp.n:
            raise InputError("must be in [0, number of experiences]", field="frozen", value=n)
        self.frozen = n
        self._converged_version = -1
        self._dirty_all = True

    def link_errors(self) -> tuple[np.ndarray, np.ndarray]:
        """(position error (m), heading error (rad)) of every active link under the current poses."""
        ex, ey, eth = self._errors(self._active_links())
        return np.hypot(ex, ey), np.abs(eth)

    def _active_links(self) -> tuple[np.ndarray, ...]:
        """The active links' (src, dst, heading, d, facing) columns."""
        act = self._link["active"]
        return tuple(self._link[name][act] for name in ("src", "dst", "heading", "d", "facing"))

    def _errors(self, links: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each link's (x, y, theta) error under the current poses (``links``: :meth:`_active_links`)."""
        a, b, heading, d, facing = links
        pose = self._exp["pose"]
        tha = pose[a, 2]
        ang = tha + heading
        ex = pose[b, 0] - (pose[a, 0] + d * np.cos(ang))
        ey = pose[b, 1] - (pose[a, 1] + d * np.sin(ang))
        eth = wrap_angle(pose[b, 2] - (tha + facing))
        return ex, ey, eth

    def _link_error(self, k: int) -> float:
        pose = self._exp["pose"]
        a, b = self._link["src"][k], self._link["dst"][k]
        ang = pose[a, 2] + self._link["heading"][k]
        d = self._link["d"][k]
        return float(math.hypot(pose[b, 0] - pose[a, 0] - d * math.cos(ang), pose[b, 1] - pose[a, 1] - d * math.sin(ang)))

    def solve(self, heading_iterations: int = 3) -> None:
        """Jump to the fixed point of eq. 8 by sparse least squares, instead of waiting for the
        sweeps to diffuse a loop-closure correction around a long loop (which takes of the order
        of (loop length)^2 sweeps). Headings first (Gauss-Newton on wrapped residuals), then
        positions for those headings; a tiny pull to the current poses fixes the free gauge.
        Frozen experiences (:meth:`freeze`) are held where they are."""
        from ratslam.pose_graph import solve_links

        self._links_since_solve = 0
        act = self._link["active"]
        if not act.any() or self.frozen >= self._exp.n:
            return
        solve_links(self._exp["pose"], self._link["src"][act], self._link["dst"][act], self._link["d"][act],
                    self._link["heading"][act], self._link["facing"][act], self.frozen, heading_iterations)
        self.solves += 1
        self._dirty_all = True

    def _relax_if_needed(self) -> None:
        """Per-frame relaxation; a converged map is not swept again until it changes. Every
        ``solve_every_links`` new links the fixed point is solved for directly first."""
        every = self.config.solve_every_links
        if every and self._links_since_solve >= every:
            self.solve()
        if self._converged_version != self.version:
            self.relax()

    def relax(self, iterations: int | None = None) -> int:
        """Eq. 8 applied ``iterations`` times to all links at once; returns sweeps done.

        Each link pulls its ends together by its error; a node moves by ``correction`` times
        the mean pull of its links (dividing by the link count keeps the all-at-once update
        stable at busy nodes). Stops once no experience moves by more than the tolerance.
        """
        c = self.config
        iterations = c.relax_iterations if iterations is None else iterations
        if c.relax_local and not self._dirty_all:
            return self._relax_local(iterations)
        if iterations > 0 and not self._dirty_all and self._settled():
            # only links made, removed or re-timed since the map converged, and the experiences
            # they touch still move less than the tolerance: the sweep below would stop at once
            # (every other experience's correction is what it was when the map converged)
            self._converged_version = self.version
            self._dirty.clear()
            self.last_relax_iterations = 0
            return 0
        n = self._exp.n
        done = 0
        if n < 2 or not self._link["active"].any():
            self.last_relax_iterations = 0
            self._dirty.clear()
            self._dirty_all = False
            return 0
        pose = self._exp["pose"]
        # the links do not change during the sweeps: gather them (and the gains) once
        links = self._active_links()
        deg = np.bincount(links[0], minlength=n) + np.bincount(links[1], minlength=n)
        gain = c.correction / np.maximum(deg, 1)
        if self.frozen:
            gain[: self.frozen] = 0.0
            keep = np.maximum(links[0], links[1]) >= self.frozen
            links = tuple(col[keep] for col in links)
            if not links[0].size:
                self.last_relax_iterations = 0
                return 0
        a, b = links[0], links[1]
        for _ in range(iterations):
            ex, ey, eth = self._errors(links)
            cx = gain * (np.bincount(a, ex, n) - np.bincount(b, ex, n))
            cy = gain * (np.bincount(a, ey, n) - np.bincount(b, ey, n))
            cth = gain * (np.bincount(a, eth, n) - np.bincount(b, eth, n))
            if max(np.max(np.abs(cx)), np.max(np.abs(cy))) < c.relax_tolerance_m and \
                    np.max(np.abs(cth)) < c.relax_tolerance_m:
                self._converged_version = self.version
                self._dirty.clear()
                self._dirty_all = False
                break
            pose[:, 0] += cx
            pose[:, 1] += cy
            pose[:, 2] = wrap_angle(pose[:, 2] + cth)
            done += 1
        else:
            if iterations > 0:
                self._dirty_all = True     # stopped short of converging: every experience may move
        self.last_relax_iterations = done
        return done

    def _corrections(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple]:
        """Eq. 8's corrections (x, y, theta) of experiences ``nodes`` from all their active links,
        computed exactly as the all-links sweep computes them (same links in the same order);
        also the links' ids and columns."""
        c = self.config
        act = self._link["active"]
        adj = self._adj
        ks = np.array(sorted({k for i in nodes.tolist() for k in adj[i]}), dtype=np.int64)
        ks = ks[act[ks]]
        links = tuple(self._link[name][ks] for name in ("src", "dst", "heading", "d", "facing"))
        a, b = links[0], links[1]
        ex, ey, eth = self._errors(links)
        ends, inv = np.unique(np.concatenate([a, b]), return_inverse=True)
        la, lb = inv[: a.size], inv[a.size:]
        m = ends.size
        deg = np.bincount(la, minlength=m) + np.bincount(lb, minlength=m)
        gain = c.correction / np.maximum(deg, 1)
        here = np.searchsorted(ends, nodes)       # the nodes' rows among the link ends
        cx = (gain * (np.bincount(la, ex, m) - np.bincount(lb, ex, m)))[here]
        cy = (gain * (np.bincount(la, ey, m) - np.bincount(lb, ey, m)))[here]
        cth = (gain * (np.bincount(la, eth, m) - np.bincount(lb, eth, m)))[here]
        return cx, cy, cth, ks, links

    def _settled(self) -> bool:
        """Whether every experience whose links changed since the map converged still moves
        less than the tolerance (then the whole map does)."""
        nodes = np.fromiter((i for i in self._dirty if i >= self.frozen), dtype=np.int64)
        if not nodes.size:
            return True
        if not self._link["active"].any():
            return False
        tol = self.config.relax_tolerance_m
        cx, cy, cth, ks, _ = self._corrections(nodes)
        if not ks.size:
            return True
        return bool(max(np.max(np.abs(cx)), np.max(np.abs(cy))) < tol and np.max(np.abs(cth)) < tol)

    def _relax_local(self, iterations: int) -> int:
        """Eq. 8 on the experiences a change reached, not on the whole map (``relax_local``).

        Starts from the ends of the links made or removed since the map last converged; each
        sweep computes, from all their links, the corrections of those experiences (the
        same corrections the all-links sweep gives them), moves them, and carries on with the
        ones that moved by the tolerance or more and their neighbours. Experiences it never
        reaches stay put, where the all-links sweep would move them by less than the tolerance
        per sweep. When the change reaches a quarter of the map, the all-links sweep takes over."""
        c = self.config
        n = self._exp.n
        pose = self._exp["pose"]
        f = self.frozen
        nodes = np.fromiter((i for i in self._dirty if i >= f), dtype=np.int64)
        done = 0
        while nodes.size and done < iterations:
            if nodes.size > max(256, n // 4):
                self._dirty_all = True
                return done + self.relax(iterations - done)
            cx, cy, cth, ks, links = self._corrections(nodes)
            if not ks.size:
                nodes = nodes[:0]
                break
            a, b = links[0], links[1]
            big = (np.maximum(np.abs(cx), np.abs(cy)) >= c.relax_tolerance_m) | (np.abs(cth) >= c.relax_tolerance_m)
            if not big.any():
                nodes = nodes[:0]
                break
            pose[nodes, 0] += cx
            pose[nodes, 1] += cy
            pose[nodes, 2] = wrap_angle(pose[nodes, 2] + cth)
            done += 1
            moved = nodes[big]
            touch = np.isin(a, moved) | np.isin(b, moved)
            nodes = np.union1d(moved, np.concatenate([a[touch], b[touch]]))
            nodes = nodes[nodes >= f]
        self._dirty = set(nodes.tolist())
        if not self._dirty:
            self._converged_version = self.version
        self.last_relax_iterations = done
        return done

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, np.ndarray]:
        d = self._exp.state("exp_")
        d.update(self._link.state("link_"))
        if self._alias.n:                    # only maps with further views (prune_radius_m) carry them
            d.update(self._alias.state("alias_"))
        d["current"] = np.array(self.current)
        d["rel"] = self.rel.copy()
        d["rel_time"] = np.array(self.rel_time)
        d["rel_reach"] = np.array(self.rel_reach)
        d["undriven_links"] = np.array(self.undriven_links)
        d["cell_size_m"] = np.array(self.cell_size_m)
        d["version"] = np.array(self.version)
        d["converged_version"] = np.array(self._converged_version)
        d["solves"] = np.array(self.solves)
        d["frozen"] = np.array(self.frozen)
        d["unrecognised_m"] = np.array(self.unrecognised_m)
        d["links_since_solve"] = np.array(self._links_since_solve)
        d["anchored_closures"] = np.array(self.anchored_closures)
        d["proximity_links"] = np.array(self.proximity_links)
        d["pruned"] = np.array(self.pruned)
        d["odometer_m"] = np.array(self.odometer_m)
        d["reentries"] = np.array(self.reentries)
        d["refused_closures"] = np.array(self.refused_closures)
        d["reentry_history"] = np.array(self._reentry, dtype=float).reshape(-1, 2)
        lc = np.array([[x.time, x.source, x.target] for x in self.loop_closures], dtype=float).reshape(-1, 3)
        d["loop_closures"] = lc
        return d

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        if "exp_view_angle" not in d and "exp_time" in d:   # saved before the column existed
            d = dict(d, exp_view_angle=np.zeros(len(np.asarray(d["exp_time"]))))
        self._exp.load("exp_", d)
        self._link.load("link_", d)
        if "alias_exp" in d and "alias_seen" not in d:   # saved before views kept when they were seen
            d = dict(d, alias_seen=np.asarray(d["exp_time"], dtype=float)[np.asarray(d["alias_exp"], dtype=np.int64)])
        if "alias_exp" in d:
            self._alias.load("alias_", d)
        else:
            self._alias.load("alias_", {f"alias_{k}": np.zeros((0,) + a.shape[1:], dtype=a.dtype)
                                        for k, a in self._alias._cols.items()})
        self._rebuild_indexes()
        self._dirty_all = True
        self.current = int(d["current"])
        self.rel = np.asarray(d["rel"], dtype=float).copy()
        self.rel_time = float(d["rel_time"])
        # saved before the rule existed: whatever was driven since is allowed (the rule is off there)
        self.rel_reach = float(d.get("rel_reach", math.hypot(self.rel[0], self.rel[1])))
        self.undriven_links = int(d.get("undriven_links", 0))
        self.cell_size_m = float(d["cell_size_m"])
        self.version = int(d["version"])
        self._converged_version = int(d["converged_version"])
        self.solves = int(d["solves"])
        self.frozen = int(d.get("frozen", 0))   # maps saved before freezing existed froze nothing
        self.unrecognised_m = float(d.get("unrecognised_m", 0.0))
        self._links_since_solve = int(d.get("links_since_solve", 0))
        self.anchored_closures = int(d.get("anchored_closures", 0))
        self.proximity_links = int(d.get("proximity_links", 0))
        self.pruned = int(d.get("pruned", 0))
        self.odometer_m = float(d.get("odometer_m", 0.0))
        self.reentries = int(d.get("reentries", 0))
        self.refused_closures = int(d.get("refused_closures", 0))
        self._reentry = [(int(e), float(o)) for e, o in np.asarray(d.get("reentry_history", np.zeros((0, 2)))).reshape(-1, 2)]
        self._pending_reentry = None
        self._packet_correction = None
        self.loop_closures = [LoopClosure(float(t), int(s), int(g)) for t, s, g in np.asarray(d["loop_closures"])]
        if self._alias.n and not (0 <= self._alias["exp"].min() and self._alias["exp"].max() < self._exp.n):
            raise ValueError("a further view refers to no experience")
        if self.current >= self._exp.n or self.rel.shape != (3,) or not 0 <= self.frozen <= self._exp.n:
            raise ValueError("experience map state is inconsistent")
