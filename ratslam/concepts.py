"""RatChat: learning room and corridor concepts from the experience map.

A teacher names the place the robot is in; the learner associates the names with
experiences through a fully connected single-layer linear network (RatChat paper,
section 4). The input pattern of a time step is the current experience and every
experience within ``zone_radius_m`` of it in the map, each active in proportion to
its closeness (section 5.3). The input layer grows with the map: experience id ``j``
is input column ``j``, and new columns get weights drawn uniformly from
``[-init_range, init_range]`` by the learner's seeded generator.

Training is batch gradient descent with momentum and an adaptive learning rate
(eq. 7, section 5.3): ``dX = m * dX_prev - eta * (1 - m) * grad``; after an epoch
that lowers the error ``eta *= 1.05``; after one that raises it by more than the
tolerance ``max_error_increase`` (1.04, MATLAB ``traingdx``'s ``max_perf_inc``) the
step is discarded, ``eta *= 0.7`` and the momentum memory is cleared. The worsening is
measured against the lowest error of the training segment, not only the previous
epoch: compared epoch to epoch, a momentum oscillation that grows by less than 4 % an
epoch is never caught and runs away (seen on dense maps: x1.026 an epoch until the
error was 1e5 times its minimum).

Recall names the most active output, or is *uncertain* when the second most active
output is more than 2/3 of the most active one.

Two choices for running online, where the paper trained offline on the finished map:
each step's zone activations are scaled to sum to 1 (``normalise_zone``: activation
*relative* to closeness, so a place seen only through one neighbour still votes with its
full weight), and recall ignores input columns that no training step ever activated
(``ignore_untrained_inputs``): experiences created after training carry only their
random initial weights, which are noise. A step with no trained experience in its zone
is uncertain (the network has no input there, only its biases).

Closeness along the map's links (``zone_distance="links"``, off in the paper's preset):
``d_ij`` is the shortest path from the active experience along the map's links, each as
long as the map distance between its ends, instead of the straight line. Where the map
lays two places side by side that the robot never drove between (drift laid a room of
section 2 within 1 m of a corridor of section 1, across a wall), the straight line joins
them and training pulls both towards each other's label; the links keep them apart. A
recall step whose active experience no training step saw (a revisit RatSLAM did not
recognise: its new experiences reach taught ones only along their own chain, at its far
ends) takes the straight-line zone over the trained experiences instead. With ``zone_from_nearest_trained`` a recall zone is
measured from the nearest trained experience (activation ``1 - (d_ij - d_min) / radius``):
a revisit that strays more than the radius from the taught path still gets an answer.

Further choices of ours (presets ``trajectory`` and ``robot``; the paper's preset keeps them off):

- ``untaught_zone="nearest"``: a recall step whose active experience no training step had
  active takes the zone of the taught experience nearest to it in the map, centred on that
  experience (offset 0 with ``zone_centre="robot"``), i.e. the input pattern the network was
  trained on there, instead of a straight-line zone over the taught experiences. An
  unrecognised revisit lies a few centimetres from the first pass (office-rooms: 0.06-0.10
  m); the straight-line zone around it also holds the far side of a door 1 m away, whose
  votes the nearest taught place's own zone does not hold.
- ``untaught_zone="nearest_links"``: the same, but where the nearest taught place is more
  than ``untaught_tie_m`` (0.25 m, an experience's length) away, the taught place is chosen
  among those at most ``untaught_tie_m`` further than the nearest as the one nearest along
  the map's links, where that is nearer along them by more than ``untaught_fold_m`` (5 m; at
  a door the two sides are a few links apart, and the straight line decides; within an
  experience's length of a taught place the robot is at it, however far the links go round). Where drift laid a section-2 room within half a metre of a section-1 corridor
  (office-rooms seed 6: room_4 at 0.48 m from corridor_1 in the map, 4 m apart on the
  floor, across a wall), the straight-line nearest is a coin toss between them; along the
  links the unrecognised revisit's own chain reaches the room it is in after 6-20 m and the
  corridor only after 45-60 m.
- ``zone_centre="robot"``: a step's zone is centred on the robot's map position, the active
  experience plus the odometry since the robot entered it (``offsets``, map frame), not on the
  experience itself: ``1 - |p - x_j| / radius``; with link distances only experiences within
  ``radius + |offset|`` of the active one along the links may be active, so a fold stays
  apart. An experience spans several steps (0.25 m in the quick variant), and where a door
  runs through one, the teacher's labels change between its steps: the zone tells its two
  sides apart, the active experience alone cannot. The offset is kept in the map frame of
  the step; relaxation later turns the experience by a degree or two, well under 1 cm here.
  The caller passes 0 where its odometry does not place the robot inside the experience
  (the RatChat agent: an experience re-entered on a revisit, entered wherever the pose cells
  reached its zone).
- ``boundary_answer``: where the 2/3 rule finds a step uncertain (a room boundary), the
  learner answers instead of abstaining. Scored by accuracy, an abstention is never correct.
  ``"winner"``: the most active output. ``"trajectory"``: the concept most active in the
  outputs accumulated along its own trajectory, ``s_t = y_t + trajectory_decay * s_{t-1}``
  (the steps of one recall, in order, continued from ``carry``): with zones centred on the
  experience, the recent steps say which side of the door the robot came from. Steps the
  rule does not flag keep their own most active output.

The module takes experience positions (an ``N x 2`` array indexed by experience id),
active experience ids and, for link distances, the links as an ``L x 2`` array of
experience ids, all as plain arrays, so it depends on no map internals.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.signal import lfilter
from scipy.spatial import cKDTree

from ratslam.atomic import atomic_open
from ratslam.errors import ConfigError, InputError, StateFileError

STATE_VERSION = 1
ZONE_DISTANCES = ("map", "links")
UNTAUGHT_ZONES = ("map", "nearest", "nearest_links")
ZONE_CENTRES = ("experience", "robot")
BOUNDARY_ANSWERS = ("abstain", "winner", "trajectory")


@dataclass(frozen=True)
class ConceptConfig:
    """Defaults of the RatChat concept learner (paper section 5.3)."""

    zone_radius_m: float = 1.0        # experiences within this map distance are inputs
    momentum: float = 0.9             # m in eq. 7
    learning_rate: float = 0.01       # initial eta in eq. 7
    lr_increase: float = 1.05         # eta multiplier after an epoch that lowers the error
    lr_decrease: float = 0.7          # eta multiplier after a discarded epoch
    max_error_increase: float = 1.04  # error ratio above which a step is discarded
    epochs: int = 2000                # epochs per training segment
    init_range: float = 0.1           # weights and biases start uniform in [-r, r]
    uncertainty_ratio: float = 2.0 / 3.0  # uncertain if second > ratio * first
    normalise_zone: bool = True       # scale each step's zone activations to sum to 1
    ignore_untrained_inputs: bool = True  # recall ignores experiences no training step saw
    zone_distance: str = "map"        # "map": straight line in the map (paper); "links": along its links
    zone_from_nearest_trained: bool = False  # recall zones measured from the nearest trained experience
    zone_centre: str = "experience"   # "experience": the active one (paper); "robot": its map point (+ odometry)
    untaught_zone: str = "map"        # "map": straight-line zone (links) / usual zone; "nearest": nearest taught's zone;
    #                                   "nearest_links": of the taught within untaught_tie_m of the nearest, the nearest along the links
    untaught_tie_m: float = 0.25      # "nearest_links": taught places this much further than the nearest tie with it
    untaught_fold_m: float = 5.0      # "nearest_links": ... and win only if nearer along the links by this much
    boundary_answer: str = "abstain"  # 2/3-uncertain steps: "abstain" (paper), "winner", "trajectory" (along the path)
    trajectory_decay: float = 0.3     # weight of the previous step's accumulated outputs (boundary_answer)

    def __post_init__(self) -> None:
        positive = ("zone_radius_m", "untaught_tie_m", "untaught_fold_m", "learning_rate", "lr_increase", "lr_decrease",
                    "max_error_increase", "init_range", "uncertainty_ratio")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
                raise ConfigError("must be a positive finite number", field=name, value=value)
        if not 0.0 <= self.momentum < 1.0:
            raise ConfigError("must be in [0, 1)", field="momentum", value=self.momentum)
        if not isinstance(self.epochs, (int, np.integer)) or self.epochs < 0:
            raise ConfigError("must be a non-negative integer", field="epochs", value=self.epochs)
        if self.lr_decrease >= 1.0:
            raise ConfigError("must be below 1", field="lr_decrease", value=self.lr_decrease)
        if self.max_error_increase < 1.0:
            raise ConfigError("must be at least 1", field="max_error_increase",
                              value=self.max_error_increase)
        if self.zone_distance not in ZONE_DISTANCES:
            raise ConfigError(f"must be one of {', '.join(ZONE_DISTANCES)}", field="zone_distance",
                              value=self.zone_distance)
        for name, choices in (("untaught_zone", UNTAUGHT_ZONES), ("boundary_answer", BOUNDARY_ANSWERS),
                              ("zone_centre", ZONE_CENTRES)):
            if getattr(self, name) not in choices:
                raise ConfigError(f"must be one of {', '.join(choices)}", field=name, value=getattr(self, name))
        decay = self.trajectory_decay
        if isinstance(decay, bool) or not isinstance(decay, (int, float)) or not 0.0 <= decay < 1.0:
            raise ConfigError("must be a number in [0, 1)", field="trajectory_decay", value=decay)
        for name in ("normalise_zone", "ignore_untrained_inputs", "zone_from_nearest_trained"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError("must be true or false", field=name, value=getattr(self, name))
        if self.uncertainty_ratio > 1.0:
            raise ConfigError("must be at most 1", field="uncertainty_ratio",
                              value=self.uncertainty_ratio)

    @classmethod
    def from_dict(cls, data: dict, *, file: str | None = None) -> "ConceptConfig":
        """Build a config from a preset mapping; unknown keys are errors."""
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise ConfigError("unknown concept parameter", file=file, field=key, value=data[key])
        return cls(**data)


#: Named concept-learner settings (overrides of ConceptConfig): the paper's method and ours.
CONCEPT_PRESETS: dict[str, dict] = {
    "paper": {},
    # 8000 epochs: at 2000 the error is still falling (7 % from epoch 1000 to 2000 on
    # office-rooms seed 9), and the narrow corridor's boundary steps are not yet fitted
    "links": {"zone_distance": "links", "zone_from_nearest_trained": True, "epochs": 8000},
    # ours: links, an unrecognised revisit takes its nearest taught place's zone, and a step
    # the 2/3 rule would leave uncertain is answered from the outputs along the trajectory
    "trajectory": {"zone_distance": "links", "zone_from_nearest_trained": True, "epochs": 8000,
                   "untaught_zone": "nearest", "boundary_answer": "trajectory", "trajectory_decay": 0.3},
    # ours: each step's zone centred on the robot's map position (along the links), an
    # unrecognised revisit on its nearest taught place (unless the links show that place is a
    # fold: nearest_links), a 2/3-uncertain step answered with the most active output (with
    # zones centred on the robot the accumulation no longer helps)
    "robot": {"zone_distance": "links", "zone_from_nearest_trained": True, "epochs": 8000,
              "zone_centre": "robot", "untaught_zone": "nearest_links", "boundary_answer": "winner"},
}


def concept_preset(name: str) -> ConceptConfig:
    """The ConceptConfig of a named preset (``paper``: straight-line zones; ``links``; ``trajectory``; ``robot``: ours)."""
    if name not in CONCEPT_PRESETS:
        raise ConfigError(f"unknown concept preset (known: {', '.join(CONCEPT_PRESETS)})",
                          field="preset", value=name)
    return ConceptConfig.from_dict(CONCEPT_PRESETS[name])


# --------------------------------------------------------------------------- inputs

def _check_positions(positions: np.ndarray) -> np.ndarray:
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] < 2:
        raise InputError("experience positions must be an N x 2 array", field="positions",
                         value=pos.shape)
    pos = pos[:, :2]
    if not np.all(np.isfinite(pos)):
        raise InputError("experience positions must be finite", field="positions",
                         value="non-finite")
    return pos


def _check_ids(active_ids, n_experiences: int) -> np.ndarray:
    ids = np.atleast_1d(np.asarray(active_ids))
    if ids.ndim != 1 or (ids.size and not np.issubdtype(ids.dtype, np.integer)):
        raise InputError("active experience ids must be a 1-D integer array",
                         field="active_ids", value=ids.dtype)
    ids = ids.astype(np.int64)
    bad = (ids < 0) | (ids >= n_experiences)
    if np.any(bad):
        raise InputError(f"experience id out of range [0, {n_experiences})",
                         field="active_ids", value=int(ids[bad][0]))
    return ids


def activation_zone(positions: np.ndarray, active_ids, radius: float = 1.0) -> sp.csr_matrix:
    """Input pattern of each time step: one row per active id, one column per experience.

    Experience ``j`` is active in row ``i`` with ``1 - d_ij / radius`` where ``d_ij`` is
    its map distance to the active experience of that step; experiences at ``radius``
    or beyond are inactive. The active experience itself has activation 1.
    """
    pos = _check_positions(positions)
    ids = _check_ids(active_ids, len(pos))
    if radius <= 0:
        raise ConfigError("must be positive", field="zone_radius_m", value=radius)
    unique_ids, inverse = np.unique(ids, return_inverse=True)
    if unique_ids.size == 0:
        return sp.csr_matrix((0, len(pos)))
    if unique_ids.size <= 16:        # a few queries (one recall per step): brute force
        d2 = ((pos[None, :, :] - pos[unique_ids][:, None, :]) ** 2).sum(axis=2)
        rows, cols = np.nonzero(d2 < radius * radius)
    else:
        neighbours = cKDTree(pos).query_ball_point(pos[unique_ids], r=radius, return_sorted=True)
        lengths = np.fromiter((len(n) for n in neighbours), dtype=np.int64, count=len(neighbours))
        cols = np.fromiter((j for n in neighbours for j in n), dtype=np.int64,
                           count=int(lengths.sum()))
        rows = np.repeat(np.arange(unique_ids.size), lengths)
    dist = np.linalg.norm(pos[cols] - pos[unique_ids[rows]], axis=1)
    values = 1.0 - dist / radius
    keep = values > 0.0
    zone = sp.csr_matrix((values[keep], (rows[keep], cols[keep])),
                         shape=(unique_ids.size, len(pos)))
    return zone[inverse]


def _check_links(links, n_experiences: int) -> np.ndarray:
    arr = np.asarray(links)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.issubdtype(arr.dtype, np.integer):
        raise InputError("links must be an L x 2 integer array of experience ids", field="links",
                         value=getattr(arr, "shape", None))
    arr = arr.astype(np.int64)
    bad = (arr < 0) | (arr >= n_experiences)
    if np.any(bad):
        raise InputError(f"link end out of range [0, {n_experiences})", field="links",
                         value=int(arr[bad][0]))
    return arr


def link_graph(positions: np.ndarray, links) -> sp.csr_matrix:
    """The map's links as an undirected graph, each edge as long as its ends' map distance."""
    pos = _check_positions(positions)
    arr = _check_links(links, len(pos))
    length = np.linalg.norm(pos[arr[:, 0]] - pos[arr[:, 1]], axis=1) + 1e-9  # 0 would drop the edge
    graph = sp.coo_matrix((length, (arr[:, 0], arr[:, 1])), shape=(len(pos), len(pos))).tocsr()
    return graph.maximum(graph.T).tocsr()


def _zone_from_distances(dist: np.ndarray, columns: np.ndarray, radius: float,
                         from_nearest: bool, n: int) -> sp.csr_matrix:
    """Rows of ``1 - d / radius`` over ``columns`` (dense distances, inf = unreachable)."""
    if from_nearest and dist.shape[1]:
        nearest = dist.min(axis=1, keepdims=True)
        dist = dist - np.where(np.isfinite(nearest), nearest, 0.0)
    values = 1.0 - dist / radius
    rows, cols = np.nonzero(values > 0.0)
    return sp.csr_matrix((values[rows, cols], (rows, columns[cols])), shape=(dist.shape[0], n))


def link_zone(positions: np.ndarray, links, active_ids, radius: float = 1.0, *,
              columns=None, from_nearest: bool = False, graph: sp.csr_matrix | None = None
              ) -> sp.csr_matrix:
    """Like :func:`activation_zone`, with ``d_ij`` the shortest path along the map's links.

    ``columns``: the experiences that may be active (default all); ``from_nearest``: distances
    counted from the nearest of them (``d_ij - d_min``), reaching past ``radius``.
    """
    pos = _check_positions(positions)
    ids = _check_ids(active_ids, len(pos))
    if radius <= 0:
        raise ConfigError("must be positive", field="zone_radius_m", value=radius)
    graph = link_graph(pos, links) if graph is None else graph
    columns = np.arange(len(pos)) if columns is None else np.asarray(columns, dtype=np.int64)
    unique_ids, inverse = np.unique(ids, return_inverse=True)
    if unique_ids.size == 0:
        return sp.csr_matrix((0, len(pos)))
    rows = []
    for start in range(0, unique_ids.size, 256):   # bounded dense blocks
        block = unique_ids[start:start + 256]
        dist = dijkstra(graph, directed=False, indices=block, limit=np.inf if from_nearest else radius)
        rows.append(_zone_from_distances(dist[:, columns], columns, radius, from_nearest, len(pos)))
    return sp.vstack(rows).tocsr()[inverse]


def map_zone_from_nearest(positions: np.ndarray, active_ids, columns, radius: float = 1.0
                          ) -> sp.csr_matrix:
    """Straight-line zone over ``columns`` measured from the nearest of them (``d_ij - d_min``)."""
    pos = _check_positions(positions)
    ids = _check_ids(active_ids, len(pos))
    columns = np.asarray(columns, dtype=np.int64)
    if ids.size == 0 or columns.size == 0:
        return sp.csr_matrix((ids.size, len(pos)))
    tree = cKDTree(pos[columns])
    nearest, _ = tree.query(pos[ids])
    rows, cols, vals = [], [], []
    for k, (q, d0) in enumerate(zip(pos[ids], nearest)):
        hits = np.asarray(tree.query_ball_point(q, r=d0 + radius), dtype=np.int64)
        values = 1.0 - (np.linalg.norm(pos[columns[hits]] - q, axis=1) - d0) / radius
        keep = values > 0.0
        rows.append(np.full(int(keep.sum()), k))
        cols.append(columns[hits[keep]])
        vals.append(values[keep])
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(ids.size, len(pos)))


def _check_offsets(offsets, n_steps: int) -> np.ndarray:
    if offsets is None:
        return np.zeros((n_steps, 2))
    off = np.asarray(offsets, dtype=float)
    if off.ndim != 2 or off.shape[0] != n_steps or off.shape[1] < 2:
        raise InputError("offsets must be one (dx, dy) per step", field="offsets", value=off.shape)
    off = off[:, :2]
    if not np.all(np.isfinite(off)):
        raise InputError("offsets must be finite", field="offsets", value="non-finite")
    return off


def points_zone_from_nearest(positions: np.ndarray, points: np.ndarray, columns, radius: float = 1.0
                             ) -> sp.csr_matrix:
    """Straight-line zone around map ``points`` over ``columns``, measured from the nearest of them."""
    pos = _check_positions(positions)
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    columns = np.asarray(columns, dtype=np.int64)
    if points.shape[0] == 0 or columns.size == 0:
        return sp.csr_matrix((points.shape[0], len(pos)))
    tree = cKDTree(pos[columns])
    nearest, _ = tree.query(points)
    hits = tree.query_ball_point(points, r=nearest + radius)
    lengths = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
    cols = np.fromiter((j for h in hits for j in h), dtype=np.int64, count=int(lengths.sum()))
    rows = np.repeat(np.arange(points.shape[0]), lengths)
    values = 1.0 - (np.linalg.norm(pos[columns[cols]] - points[rows], axis=1) - nearest[rows]) / radius
    keep = values > 0.0
    return sp.csr_matrix((values[keep], (rows[keep], columns[cols[keep]])), shape=(points.shape[0], len(pos)))


def robot_zone(positions: np.ndarray, active_ids, offsets, radius: float = 1.0, *, links=None,
               columns=None) -> sp.csr_matrix:
    """Zone centred on the robot's map point ``x_e + offset`` (``e`` the step's active experience).

    Experience ``j`` is active with ``1 - |x_e + offset - x_j| / radius``. With ``links``, only
    experiences within ``radius + |offset|`` of ``e`` along the links may be active (the
    straight line decides how much, the links whether). ``columns``: those that may be active.
    """
    pos = _check_positions(positions)
    ids = _check_ids(active_ids, len(pos))
    off = _check_offsets(offsets, ids.size)
    if radius <= 0:
        raise ConfigError("must be positive", field="zone_radius_m", value=radius)
    n = len(pos)
    if ids.size == 0:
        return sp.csr_matrix((0, n))
    points = pos[ids] + off
    reach = radius + np.linalg.norm(off, axis=1)
    if links is None:
        hits = cKDTree(pos).query_ball_point(points, r=radius)
        lengths = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
        cols = np.fromiter((j for h in hits for j in h), dtype=np.int64, count=int(lengths.sum()))
        rows = np.repeat(np.arange(ids.size), lengths)
    else:
        graph = link_graph(pos, links)
        unique_ids, inverse = np.unique(ids, return_inverse=True)
        limit = float(reach.max())
        blocks = []
        for start in range(0, unique_ids.size, 256):   # bounded dense blocks
            dist = dijkstra(graph, directed=False, indices=unique_ids[start:start + 256], limit=limit)
            r_, c_ = np.nonzero(np.isfinite(dist))
            blocks.append(sp.csr_matrix((dist[r_, c_] + 1e-9, (r_, c_)), shape=(dist.shape[0], n)))
        along = sp.vstack(blocks).tocsr()[inverse]          # link distance from each step's e
        rows = np.repeat(np.arange(ids.size), np.diff(along.indptr))
        cols = along.indices.astype(np.int64)
        inside = along.data <= reach[rows] + 1e-9
        rows, cols = rows[inside], cols[inside]
    values = 1.0 - np.linalg.norm(pos[cols] - points[rows], axis=1) / radius
    keep = values > 0.0
    if columns is not None:
        allowed = np.zeros(n, dtype=bool)
        allowed[np.asarray(columns, dtype=np.int64)] = True
        keep &= allowed[cols]
    return sp.csr_matrix((values[keep], (rows[keep], cols[keep])), shape=(ids.size, n))


def zone_inputs(config: ConceptConfig, positions: np.ndarray, active_ids, links=None, columns=None,
                from_nearest: bool = False) -> sp.csr_matrix:
    """Zone activations by ``config.zone_distance`` (``columns``: the experiences that may be active)."""
    pos = _check_positions(positions)
    r = config.zone_radius_m
    if config.zone_distance == "links":
        if links is None:
            raise InputError("zone_distance 'links' needs the map's links", field="links", value=None)
        return link_zone(pos, links, active_ids, r, columns=columns, from_nearest=from_nearest)
    if from_nearest:
        return map_zone_from_nearest(pos, active_ids, np.arange(len(pos)) if columns is None else columns, r)
    X = activation_zone(pos, active_ids, r)
    if columns is not None:
        keep = np.zeros(len(pos))
        keep[np.asarray(columns, dtype=np.int64)] = 1.0
        X = (X @ sp.diags(keep)).tocsr()
        X.eliminate_zeros()
    return X


# ------------------------------------------------------------------------ optimiser

@dataclass(frozen=True)
class TrainingReport:
    """What one training segment did."""

    epochs: int
    initial_error: float
    final_error: float
    final_learning_rate: float
    accepted_steps: int
    discarded_steps: int
    error_history: np.ndarray      # error after each epoch (of the kept parameters)
    learning_rate_history: np.ndarray  # eta used in each epoch


ErrorAndGradient = Callable[[np.ndarray], tuple[float, np.ndarray]]


class MomentumAdaptiveDescent:
    """Gradient descent with momentum and adaptive learning rate (eq. 7, section 5.3).

    ``error_and_gradient(x)`` returns the error at ``x`` and its gradient. Each
    :meth:`epoch` proposes ``dx = m * dx_prev - eta * (1 - m) * g`` and evaluates the
    error there once. The step is kept unless the error exceeds ``max_error_increase``
    times the lowest error reached so far; a kept step that lowers the error (below
    the previous epoch's) multiplies eta by ``lr_increase``; a discarded one multiplies
    it by ``lr_decrease`` and clears the momentum memory.
    """

    def __init__(self, x0: np.ndarray, error_and_gradient: ErrorAndGradient,
                 config: ConceptConfig | None = None) -> None:
        self.config = config or ConceptConfig()
        self.error_and_gradient = error_and_gradient
        self.x = np.array(x0, dtype=float)
        self.error, self.gradient = error_and_gradient(self.x)
        self.best_error = float(self.error)
        self.learning_rate = float(self.config.learning_rate)
        self.delta = np.zeros_like(self.x)
        self.accepted = 0
        self.discarded = 0

    def epoch(self) -> bool:
        """Run one epoch; return True if its step was kept."""
        cfg = self.config
        delta = cfg.momentum * self.delta - self.learning_rate * (1.0 - cfg.momentum) * self.gradient
        x_new = self.x + delta
        error_new, gradient_new = self.error_and_gradient(x_new)
        if not np.isfinite(error_new) or error_new > self.best_error * cfg.max_error_increase:
            self.learning_rate *= cfg.lr_decrease
            self.delta = np.zeros_like(self.x)
            self.discarded += 1
            return False
        if error_new < self.error:
            self.learning_rate *= cfg.lr_increase
        self.x, self.error, self.gradient, self.delta = x_new, error_new, gradient_new, delta
        self.best_error = min(self.best_error, float(error_new))
        self.accepted += 1
        return True

    def run(self, epochs: int) -> TrainingReport:
        """Run ``epochs`` epochs and report the error and rate after each."""
        initial = float(self.error)
        errors = np.empty(epochs)
        rates = np.empty(epochs)
        for k in range(epochs):
            rates[k] = self.learning_rate
            self.epoch()
            errors[k] = self.error
        return TrainingReport(epochs=epochs, initial_error=initial, final_error=float(self.error),
                              final_learning_rate=float(self.learning_rate),
                              accepted_steps=self.accepted, discarded_steps=self.discarded,
                              error_history=errors, learning_rate_history=rates)


def linear_mse(inputs: sp.spmatrix | np.ndarray, targets: np.ndarray,
               n_outputs: int, n_inputs: int) -> ErrorAndGradient:
    """Mean squared error of ``Y = X W^T + b`` and its gradient, over packed ``[W, b]``.

    The parameter vector is ``W`` (``n_outputs x n_inputs``, row-major) followed by ``b``.
    The error is the mean over samples and outputs of ``(y - t)^2``.
    """
    X = sp.csr_matrix(inputs)
    XT = X.T.tocsr()
    T = np.asarray(targets, dtype=float)
    scale = 2.0 / max(T.size, 1)
    n_w = n_outputs * n_inputs

    def error_and_gradient(params: np.ndarray) -> tuple[float, np.ndarray]:
        W = params[:n_w].reshape(n_outputs, n_inputs)
        b = params[n_w:]
        residual = np.asarray(X @ W.T) + b - T
        error = float(np.mean(residual * residual)) if T.size else 0.0
        grad = np.empty_like(params)
        grad[:n_w] = (scale * np.asarray(XT @ residual)).T.ravel()
        grad[n_w:] = scale * residual.sum(axis=0)
        return error, grad

    return error_and_gradient


# ----------------------------------------------------------------------------- recall

def uncertain_mask(outputs: np.ndarray, ratio: float = 2.0 / 3.0) -> np.ndarray:
    """True where the second most active output is more than ``ratio`` of the most active.

    A row whose most active output is not positive is uncertain too (the ratio test
    is meaningless there). A single output is uncertain only when it is not positive.
    """
    out = np.atleast_2d(np.asarray(outputs, dtype=float))
    if out.shape[1] == 0:
        return np.ones(out.shape[0], dtype=bool)
    if out.shape[1] == 1:
        return out[:, 0] <= 0.0
    top_two = -np.partition(-out, 1, axis=1)[:, :2]
    first, second = top_two[:, 0], top_two[:, 1]
    return (second > ratio * first) | (first <= 0.0)


def accumulate(outputs: np.ndarray, decay: float, carry=None) -> tuple[np.ndarray, np.ndarray]:
    """``s_t = y_t + decay * s_{t-1}`` down the rows (``s_{-1}`` = ``carry``, default 0); returns s and its last row."""
    y = np.atleast_2d(np.asarray(outputs, dtype=float))
    prev = np.zeros(y.shape[1]) if carry is None else np.asarray(carry, dtype=float).reshape(-1)
    if prev.shape != (y.shape[1],):
        raise InputError("carry must hold one value per concept", field="carry", value=prev.shape)
    if y.shape[0] == 0:
        return y.copy(), prev.copy()
    s, _ = lfilter([1.0], [1.0, -float(decay)], y, axis=0, zi=(decay * prev)[None, :])
    return s, s[-1].copy()


@dataclass(frozen=True)
class Recall:
    """Recall of a batch of time steps: index -1 and label None mean 'uncertain'."""

    indices: np.ndarray        # concept index per step, -1 when uncertain
    labels: tuple              # concept name per step, None when uncertain
    uncertain: np.ndarray      # bool per step
    winner: np.ndarray         # index of the most active output (even when uncertain)
    outputs: np.ndarray        # network outputs, steps x concepts
    boundary: np.ndarray | None = None  # bool per step: 2/3-uncertain, answered along the trajectory
    carry: np.ndarray | None = None     # accumulated outputs after the last step (next recall's carry)


# ---------------------------------------------------------------------------- learner

class ConceptLearner:
    """The RatChat language agent: experiences in, one output per concept out."""

    def __init__(self, config: ConceptConfig | None = None, concepts: Sequence[str] = (),
                 *, seed: int | None = None, rng: np.random.Generator | None = None) -> None:
        if rng is not None and seed is not None:
            raise ConfigError("give either seed or rng, not both", field="seed", value=seed)
        self.config = config or ConceptConfig()
        self.rng = rng if rng is not None else np.random.default_rng(0 if seed is None else seed)
        self._concepts: list[str] = []
        self.weights = np.zeros((0, 0))
        self.bias = np.zeros(0)
        self._example_ids = np.zeros(0, dtype=np.int64)
        self._example_labels = np.zeros(0, dtype=np.int64)
        self._example_offsets = np.zeros((0, 2))
        self.trained_inputs = np.zeros(0, dtype=bool)
        self.taught_inputs = np.zeros(0, dtype=bool)   # experiences active in a training step
        self.last_report: TrainingReport | None = None
        self._init_range = self.config.init_range
        self.add_concepts(concepts)

    # -- structure -------------------------------------------------------------------
    @property
    def concepts(self) -> tuple[str, ...]:
        return tuple(self._concepts)

    @property
    def n_inputs(self) -> int:
        return self.weights.shape[1]

    def add_concepts(self, names: Sequence[str]) -> None:
        """Add output units for names not yet known (weights and bias from the generator)."""
        for name in names:
            if not isinstance(name, str) or not name:
                raise InputError("concept names must be non-empty strings", field="concepts",
                                 value=name)
            if name in self._concepts:
                continue
            r = self._init_range
            self._concepts.append(name)
            self.weights = np.vstack([self.weights, self.rng.uniform(-r, r, (1, self.n_inputs))])
            self.bias = np.append(self.bias, self.rng.uniform(-r, r))

    def grow_inputs(self, n_experiences: int) -> None:
        """Make sure experience ids ``0 .. n_experiences-1`` have input columns."""
        extra = int(n_experiences) - self.n_inputs
        if extra > 0:
            r = self._init_range
            new = self.rng.uniform(-r, r, (len(self._concepts), extra))
            self.weights = np.hstack([self.weights, new])
            self.trained_inputs = np.concatenate([self.trained_inputs, np.zeros(extra, dtype=bool)])
            self.taught_inputs = np.concatenate([self.taught_inputs, np.zeros(extra, dtype=bool)])

    def concept_index(self, labels: Sequence[str]) -> np.ndarray:
        """Indices of known concept names; unknown names raise InputError."""
        lookup = {name: k for k, name in enumerate(self._concepts)}
        try:
            return np.fromiter((lookup[label] for label in labels), dtype=np.int64,
                               count=len(labels))
        except KeyError as exc:
            raise InputError("unknown concept", field="labels", value=exc.args[0]) from None

    # -- teaching --------------------------------------------------------------------
    def add_examples(self, active_ids, labels: Sequence[str], offsets=None) -> None:
        """Remember the teacher's labels for these time steps (active experience ids).

        ``offsets``: the robot's map (dx, dy) from the active experience at each step (used
        with ``zone_centre="robot"``; default 0).
        """
        ids, labels = _taught_examples(active_ids, labels)
        off = _check_offsets(offsets, ids.size)
        self.add_concepts([label for label in dict.fromkeys(labels)])
        self._example_ids = np.concatenate([self._example_ids, ids.astype(np.int64)])
        self._example_labels = np.concatenate([self._example_labels, self.concept_index(labels)])
        self._example_offsets = np.vstack([self._example_offsets, off])

    @property
    def n_examples(self) -> int:
        return int(self._example_ids.size)

    def train(self, positions: np.ndarray, epochs: int | None = None, *, links=None) -> TrainingReport:
        """Train on every example taught so far, with inputs from the current map.

        Training continues from the current weights (incremental teaching); each call
        is one training segment with a fresh learning rate and momentum. ``links``
        (``L x 2`` experience ids) is needed when ``zone_distance`` is ``"links"``.
        """
        return self.fit(positions, self._example_ids, self._example_labels, epochs=epochs, links=links,
                        offsets=self._example_offsets)

    def fit(self, positions: np.ndarray, active_ids, label_indices, epochs: int | None = None, *,
            links=None, offsets=None) -> TrainingReport:
        """One training segment on explicit examples (concept indices as targets)."""
        pos = _check_positions(positions)
        ids = _check_ids(active_ids, len(pos))
        targets_idx = np.asarray(label_indices, dtype=np.int64)
        if targets_idx.shape != ids.shape:
            raise InputError("need one label per active experience id", field="labels",
                             value=(ids.size, targets_idx.size))
        if targets_idx.size and (targets_idx.min() < 0 or targets_idx.max() >= len(self._concepts)):
            raise InputError("label index out of range", field="labels",
                             value=int(targets_idx.max()))
        epochs = self.config.epochs if epochs is None else int(epochs)
        self.grow_inputs(len(pos))
        if self.config.zone_centre == "robot":
            if self.config.zone_distance == "links" and links is None:
                raise InputError("zone_distance 'links' needs the map's links", field="links", value=None)
            X = robot_zone(pos, ids, offsets, self.config.zone_radius_m,
                           links=links if self.config.zone_distance == "links" else None)
        else:
            X = zone_inputs(self.config, pos, ids, links)
        if self.config.normalise_zone:
            X = _normalise_rows(X)
        self.trained_inputs[:X.shape[1]] |= X.getnnz(axis=0) > 0
        self.taught_inputs[ids] = True
        K, D = self.weights.shape
        T = np.zeros((ids.size, K))
        T[np.arange(ids.size), targets_idx] = 1.0
        objective = linear_mse(X, T, K, D)
        optimiser = MomentumAdaptiveDescent(np.concatenate([self.weights.ravel(), self.bias]),
                                            objective, self.config)
        report = optimiser.run(epochs)
        self.weights = optimiser.x[:K * D].reshape(K, D).copy()
        self.bias = optimiser.x[K * D:].copy()
        self.last_report = report
        return report

    # -- recall ----------------------------------------------------------------------
    def inputs(self, positions: np.ndarray, active_ids, *, links=None, offsets=None) -> sp.csr_matrix:
        """The input pattern of each step as the network sees it (steps x n_inputs).

        Experiences the network has no column for yet count 0; with
        ``ignore_untrained_inputs`` so do columns no training step activated. With link
        distances, a step with no trained experience within the radius along the links
        takes the straight-line zone; with ``untaught_zone="nearest"`` an untaught active
        experience takes the zone of its nearest taught one (see the module docstring).
        """
        cfg = self.config
        pos = _check_positions(positions)
        ids = _check_ids(active_ids, len(pos))
        off = _check_offsets(offsets, ids.size)
        if cfg.untaught_zone in ("nearest", "nearest_links"):   # centred on the taught place, as trained
            snapped = self.nearest_taught(pos, ids, links=links if cfg.untaught_zone == "nearest_links" else None)
            off = np.where((snapped != ids)[:, None], 0.0, off)
            ids = snapped
        D = self.n_inputs
        columns = np.flatnonzero(self.trained_inputs) if cfg.ignore_untrained_inputs else \
            np.arange(min(D, len(pos)))
        columns = columns[columns < len(pos)]
        nearest = cfg.zone_from_nearest_trained
        if cfg.zone_centre == "robot":
            if cfg.zone_distance == "links" and links is None:
                raise InputError("zone_distance 'links' needs the map's links", field="links", value=None)
            X = robot_zone(pos, ids, off, cfg.zone_radius_m,
                           links=links if cfg.zone_distance == "links" else None, columns=columns)
            empty = np.flatnonzero(X.getnnz(axis=1) == 0)
            if nearest and empty.size:   # the robot strayed from every trained experience
                place = sp.csr_matrix((np.ones(empty.size), (empty, np.arange(empty.size))),
                                      shape=(ids.size, empty.size))
                X = (X + place @ points_zone_from_nearest(pos, pos[ids[empty]] + off[empty], columns,
                                                          cfg.zone_radius_m)).tocsr()
        elif cfg.zone_distance == "links":
            X = zone_inputs(cfg, pos, ids, links, columns)
            taught = np.zeros(len(pos), dtype=bool)
            taught[:self.taught_inputs.size] = self.taught_inputs[:len(pos)]
            # an experience no training step had active (RatSLAM did not recognise the
            # place) reaches taught ones only along its own chain: straight line instead,
            # over the taught experiences (weights fitted as a zone's centre)
            empty = np.flatnonzero((X.getnnz(axis=1) == 0) | ~taught[ids])
            if empty.size:
                X = sp.csr_matrix(sp.diags(np.isin(np.arange(ids.size), empty, invert=True).astype(float)) @ X)
                X_map = zone_inputs(replace(cfg, zone_distance="map"), pos, ids[empty], None,
                                    np.flatnonzero(taught), nearest)
                place = sp.csr_matrix((np.ones(empty.size), (empty, np.arange(empty.size))),
                                      shape=(ids.size, empty.size))
                X = (X + place @ X_map).tocsr()
        else:
            X = zone_inputs(cfg, pos, ids, links, columns, nearest)
        X = X[:, :D] if X.shape[1] >= D else sp.hstack([X, sp.csr_matrix((X.shape[0], D - X.shape[1]))]).tocsr()
        X.eliminate_zeros()
        return _normalise_rows(X) if cfg.normalise_zone else X

    def outputs(self, positions: np.ndarray, active_ids, *, links=None, offsets=None) -> np.ndarray:
        """Network outputs (steps x concepts)."""
        return np.asarray(self.inputs(positions, active_ids, links=links, offsets=offsets) @ self.weights.T) + self.bias

    def nearest_taught(self, positions: np.ndarray, active_ids, *, links=None) -> np.ndarray:
        """Each id, or where no training step had it active, the taught experience nearest in the
        map. With ``links``, a fold test where that nearest is more than ``untaught_tie_m`` away:
        of the taught ones at most ``untaught_tie_m`` further than it, the one nearest along the
        links replaces it where it is nearer along them by more than ``untaught_fold_m`` (the
        map joins the straight-line nearest to the robot's chain only by a long way round:
        drift laid it there)."""
        pos = _check_positions(positions)
        ids = _check_ids(active_ids, len(pos))
        taught = np.flatnonzero(self.taught_inputs[:len(pos)])
        new = np.flatnonzero(~np.isin(ids, taught))
        if taught.size == 0 or new.size == 0:
            return ids
        out = ids.copy()
        tree = cKDTree(pos[taught])
        d_min, nearest = tree.query(pos[ids[new]])
        out[new] = taught[nearest]
        if links is None:
            return out
        tie = self.config.untaught_tie_m
        unique, first, inverse = np.unique(ids[new], return_index=True, return_inverse=True)
        doubtful = np.flatnonzero(d_min[first] > tie)  # within an experience's length of a taught place: at it
        if doubtful.size == 0:
            return out
        along = dijkstra(link_graph(pos, links), directed=False, indices=unique[doubtful])
        for row, u in enumerate(doubtful):
            k = first[u]
            near = taught[tree.query_ball_point(pos[unique[u]], r=float(d_min[k]) + tie)]
            reach = along[row, near]
            best = int(np.argmin(reach))
            if np.isfinite(reach[best]) and reach[best] + self.config.untaught_fold_m < along[row, out[new[k]]]:
                out[new[inverse == u]] = near[best]
        return out

    def recall(self, positions: np.ndarray, active_ids, *, links=None, offsets=None, carry=None) -> Recall:
        """Concept of the most active output per step, or uncertain by the 2/3 rule.

        With ``boundary_answer="trajectory"`` the ids are consecutive steps of one trajectory
        and a 2/3-uncertain step is answered with the most active of the outputs accumulated
        along it; ``carry`` (the previous recall's :attr:`Recall.carry`) continues a
        trajectory recalled one step at a time. ``offsets``: see :meth:`add_examples`.
        """
        cfg = self.config
        X = self.inputs(positions, active_ids, links=links, offsets=offsets)
        out = np.asarray(X @ self.weights.T) + self.bias
        uncertain = uncertain_mask(out, cfg.uncertainty_ratio)
        no_input = X.getnnz(axis=1) == 0 if cfg.ignore_untrained_inputs else np.zeros(out.shape[0], bool)
        uncertain |= no_input
        winner = out.argmax(axis=1) if out.shape[1] else np.full(out.shape[0], -1)
        indices = np.where(uncertain, -1, winner)
        boundary = new_carry = None
        if cfg.boundary_answer != "abstain" and out.shape[1]:
            evidence = np.where(no_input[:, None], 0.0, out)   # a step with no input adds nothing
            decay = cfg.trajectory_decay if cfg.boundary_answer == "trajectory" else 0.0
            accumulated, new_carry = accumulate(evidence, decay, carry)
            best = accumulated.argmax(axis=1)
            positive = accumulated[np.arange(out.shape[0]), best] > 0.0
            boundary = uncertain & ~no_input & positive
            indices = np.where(boundary, best, indices)
            uncertain = uncertain & ~boundary
        labels = tuple(None if k < 0 else self._concepts[k] for k in indices)
        return Recall(indices=indices, labels=labels, uncertain=uncertain, winner=winner,
                      outputs=out, boundary=boundary, carry=new_carry)

    # -- persistence -----------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything needed to restore the learner, as a flat dict of numpy arrays.

        Strings (config, generator state) are JSON in 0-d string arrays, so the dict can
        be stored beside the map's own arrays (e.g. under a ``concepts/`` prefix in one
        ``.npz``).
        """
        return {
            "version": np.array(STATE_VERSION),
            "config": np.array(json.dumps(asdict(self.config))),
            "concepts": np.array(self._concepts, dtype=str),
            "weights": self.weights.copy(),
            "bias": self.bias.copy(),
            "example_ids": self._example_ids.copy(),
            "example_labels": self._example_labels.copy(),
            "example_offsets": self._example_offsets.copy(),
            "trained_inputs": self.trained_inputs.copy(),
            "taught_inputs": self.taught_inputs.copy(),
            "rng_state": np.array(json.dumps(self.rng.bit_generator.state)),
        }

    def load_state_dict(self, state: dict, *, file: str | None = None) -> None:
        """Restore from :meth:`state_dict`; malformed state raises StateFileError."""
        try:
            version = int(np.asarray(state["version"]))
            if version != STATE_VERSION:
                raise StateFileError("unsupported concept state version", file=file,
                                     field="version", value=version)
            config = ConceptConfig.from_dict(_as_mapping(state["config"]), file=file)
            concepts = [str(c) for c in np.asarray(state["concepts"]).tolist()]
            weights = np.asarray(state["weights"], dtype=float)
            bias = np.asarray(state["bias"], dtype=float).ravel()
            ids = np.asarray(state["example_ids"], dtype=np.int64).ravel()
            labels = np.asarray(state["example_labels"], dtype=np.int64).ravel()
            offsets = np.asarray(state["example_offsets"], dtype=float) if "example_offsets" in state \
                else np.zeros((ids.size, 2))          # written before offsets were kept
            trained = np.asarray(state["trained_inputs"], dtype=bool).ravel()
            if "taught_inputs" in state:
                taught = np.asarray(state["taught_inputs"], dtype=bool).ravel()
            else:   # written before taught flags were kept: the examples were all trained
                taught = np.zeros(trained.shape, dtype=bool)
                taught[ids[(ids >= 0) & (ids < trained.size)]] = True
            rng_state = json.loads(str(np.asarray(state["rng_state"])))
        except KeyError as exc:
            raise StateFileError("missing entry", file=file, field=str(exc.args[0])) from None
        except (TypeError, ValueError) as exc:
            raise StateFileError(f"malformed entry: {exc}", file=file) from None
        if weights.ndim != 2 or weights.shape[0] != len(concepts):
            raise StateFileError("weights must be concepts x inputs", file=file, field="weights",
                                 value=weights.shape)
        if trained.shape != (weights.shape[1],) or taught.shape != trained.shape:
            raise StateFileError("one trained flag per input", file=file, field="trained_inputs",
                                 value=trained.shape)
        if bias.shape != (len(concepts),):
            raise StateFileError("one bias per concept", file=file, field="bias", value=bias.shape)
        if ids.shape != labels.shape or (labels.size and (labels.min() < 0
                                                          or labels.max() >= len(concepts))):
            raise StateFileError("examples do not match the concepts", file=file,
                                 field="example_labels", value=labels.shape)
        if offsets.shape != (ids.size, 2) or not np.all(np.isfinite(offsets)):
            raise StateFileError("one finite (dx, dy) per example", file=file, field="example_offsets",
                                 value=offsets.shape)
        if not (np.all(np.isfinite(weights)) and np.all(np.isfinite(bias))):
            raise StateFileError("weights must be finite", file=file, field="weights",
                                 value="non-finite")
        rng = np.random.default_rng()
        try:
            rng.bit_generator.state = rng_state
        except (TypeError, ValueError, KeyError) as exc:
            raise StateFileError(f"bad generator state: {exc}", file=file, field="rng_state") from None
        self.config, self._concepts = config, concepts
        self.weights, self.bias = weights, bias
        self._example_ids, self._example_labels = ids, labels
        self._example_offsets = offsets
        self.trained_inputs = trained
        self.taught_inputs = taught
        self._init_range = config.init_range
        self.rng = rng

    def save(self, path: str | os.PathLike) -> None:
        """Write the state to an ``.npz`` file atomically (temporary name, then rename)."""
        _atomic_savez(path, self.state_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ConceptLearner":
        """Read a learner written by :meth:`save`."""
        try:
            with np.load(path, allow_pickle=False) as data:
                state = {key: data[key] for key in data.files}
        except (OSError, ValueError) as exc:
            raise StateFileError(f"cannot read concept state: {exc}", file=str(path)) from None
        learner = cls()
        learner.load_state_dict(state, file=str(path))
        return learner


def _normalise_rows(X: sp.csr_matrix) -> sp.csr_matrix:
    """Rows scaled to sum to 1 (rows that sum to 0 stay 0)."""
    sums = np.asarray(X.sum(axis=1)).ravel()
    scale = np.divide(1.0, sums, out=np.zeros_like(sums), where=sums > 0)
    return sp.csr_matrix(sp.diags(scale) @ X)


def _as_mapping(value) -> dict:
    if isinstance(value, dict):
        return value
    return json.loads(str(np.asarray(value)))


def _taught_examples(active_ids, labels: Sequence[str]) -> tuple[np.ndarray, list[str]]:
    """Validate a teacher's examples: one label per non-negative integer experience id."""
    ids = np.atleast_1d(np.asarray(active_ids))
    labels = list(labels)
    if ids.ndim != 1 or len(labels) != ids.size:
        raise InputError("need one label per active experience id", field="labels",
                         value=(ids.size, len(labels)))
    if ids.size and (not np.issubdtype(ids.dtype, np.integer) or ids.min() < 0):
        raise InputError("active experience ids must be non-negative integers",
                         field="active_ids", value=ids.dtype)
    return ids, labels


def _atomic_savez(path: str | os.PathLike, arrays: dict) -> None:
    with atomic_open(path, "wb") as handle:
        np.savez(handle, **arrays)


# --------------------------------------------------------------------------- baseline

class NearestLabelBaseline:
    """Plain baseline: the label of the nearest labelled experience in the map.

    Each taught experience keeps its most frequent label (ties: the concept taught
    first). A query takes the label of the labelled experience nearest in map
    position to its active experience; it is never uncertain.
    """

    def __init__(self) -> None:
        self._concepts: list[str] = []
        self._counts = np.zeros((0, 0), dtype=np.int64)   # experience id x concept

    @property
    def concepts(self) -> tuple[str, ...]:
        return tuple(self._concepts)

    def add_examples(self, active_ids, labels: Sequence[str]) -> None:
        ids, labels = _taught_examples(active_ids, labels)
        for label in labels:
            if label not in self._concepts:
                self._concepts.append(label)
        lookup = {name: k for k, name in enumerate(self._concepts)}
        rows = max(self._counts.shape[0], int(ids.max()) + 1 if ids.size else 0)
        grown = np.zeros((rows, len(self._concepts)), dtype=np.int64)
        grown[:self._counts.shape[0], :self._counts.shape[1]] = self._counts
        np.add.at(grown, (ids.astype(np.int64), [lookup[label] for label in labels]), 1)
        self._counts = grown

    def experience_labels(self) -> tuple[np.ndarray, np.ndarray]:
        """Labelled experience ids and the concept index each one carries."""
        ids = np.flatnonzero(self._counts.sum(axis=1) > 0)
        return ids, self._counts[ids].argmax(axis=1) if ids.size else np.zeros(0, dtype=np.int64)

    def predict(self, positions: np.ndarray, active_ids) -> tuple:
        """Label (a concept name) per query; None when nothing has been taught."""
        pos = _check_positions(positions)
        ids = _check_ids(active_ids, len(pos))
        labelled, label_idx = self.experience_labels()
        inside = labelled < len(pos)
        labelled, label_idx = labelled[inside], label_idx[inside]
        if labelled.size == 0:
            return tuple(None for _ in ids)
        if ids.size <= 16:
            d2 = ((pos[labelled][None, :, :] - pos[ids][:, None, :]) ** 2).sum(axis=2)
            nearest = d2.argmin(axis=1)
        else:
            _, nearest = cKDTree(pos[labelled]).query(pos[ids])
        return tuple(self._concepts[k] for k in label_idx[np.atleast_1d(nearest)])
