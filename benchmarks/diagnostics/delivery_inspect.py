"""Step-by-step snapshots of one delivery's local view, and a plot of them.

A trace (:mod:`benchmarks.diagnostics.delivery_trace`) says when a delivery went wrong; an inspection
says why the local planner did what it did then: every step of one delivery keeps the laser
evidence grid, the local path, the map route and the blocked zones, all in the odometry
frame (:meth:`RatSLAMNavigator.local_view`). ``python -m benchmarks.kinds.delivery --inspect N``
writes ``inspect_N.npz`` and stops after delivery N; ``ratsim trace RUN --delivery N --local
FILE --at T,...`` draws the views T seconds into it.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from benchmarks.harness.errors import UsageError
from benchmarks.harness.fileio import write_bytes_atomic

ROUTE_POINTS = 120   # the route's first points kept per step (the rest lies beyond the grid)
PATH_POINTS = 200    # the local path's points kept per step (a 16 m grid at 0.1 m: fewer)
ZONES = 96           # blocked zones kept per step
EVIDENCE_SCALE = 50.0  # evidence is stored as int8 of this many steps per unit (saturates at +-2)


def _padded(points: np.ndarray, n: int, width: int) -> np.ndarray:
    out = np.full((n, width), np.nan)
    k = min(n, len(points))
    out[:k] = points[:k]
    return out


class DeliveryInspector:
    """Collects :meth:`RatSLAMNavigator.local_view` at every step of delivery ``index``
    (``deliver``'s ``on_step`` hook, beside the trace's)."""

    def __init__(self, nav, index: int) -> None:
        self.nav, self.index = nav, int(index)
        self.rows: dict[str, list] = {}
        self.resolution = self.occupied = np.nan

    def record(self, info: dict) -> None:
        view = self.nav.local_view()
        if view is None:
            return
        self.resolution, self.occupied = view["resolution"], view["occupied"]
        row = {"t": float(info["t"]), "truth": np.asarray(info["pose"], float), "pose": view["pose"],
               "origin": view["origin"],
               "evidence": np.clip(np.round(view["evidence"] * EVIDENCE_SCALE), -127, 127).astype(np.int8),
               "local_path": _padded(view["local_path"], PATH_POINTS, 2),
               "route": _padded(view["route"], ROUTE_POINTS, 2),
               "route_experiences": _padded(view["route_experiences"][:, None], ROUTE_POINTS, 1)[:, 0],
               "zones": _padded(view["zones"], ZONES, 3)}
        for k, v in row.items():
            self.rows.setdefault(k, []).append(v)

    def save(self, path: Path, made_at: np.ndarray | None = None) -> Path:
        """Write the snapshots as stacked arrays (``np.load``), atomically and compressed, with
        the experience map as it ends the delivery (poses, links) and, given ``made_at``, each
        experience's true place when made (ground truth, to judge the route's links with
        :mod:`benchmarks.diagnostics.link_truth`)."""
        if not self.rows:
            raise UsageError("no step of the delivery was recorded", field="delivery", value=self.index)
        em = self.nav.slam.experience_map
        links = em.links()
        made = np.full((0, 2), np.nan) if made_at is None else np.asarray(made_at, float).reshape(-1, 2)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, delivery=np.array(self.index), resolution=np.array(self.resolution),
                            occupied=np.array(self.occupied), map_poses=em.poses.copy(), made_at=made,
                            tour_end_time=np.array(np.nan if self.nav.tour_end_time is None else self.nav.tour_end_time),
                            **{f"link_{k}": links[k] for k in ("src", "dst", "d", "dt", "confidence", "time")},
                            **{k: np.stack(v) for k, v in self.rows.items()})
        return write_bytes_atomic(path, buffer.getvalue())


INSPECT_ARRAYS = ("delivery", "resolution", "occupied", "t", "truth", "pose", "origin", "evidence", "local_path",
                  "route", "zones")


def load_inspection(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of an ``inspect_N.npz``; UsageError naming the file when it is missing,
    corrupt or lacks an array."""
    from benchmarks.diagnostics.delivery_trace import load_arrays

    return load_arrays(Path(path), INSPECT_ARRAYS, "inspection", "arrays",
                       "no inspection (run python -m benchmarks.kinds.delivery with --inspect N)")


def steps_at(data: dict[str, np.ndarray], times_s) -> np.ndarray:
    """The snapshot nearest each of ``times_s`` (seconds into the delivery); UsageError for
    a time outside it."""
    t = data["t"] - data["t"][0]
    out = []
    for when in times_s:
        if not (-1e-9 <= when <= t[-1] + 1e-9):
            raise UsageError(f"outside the delivery (0 to {t[-1]:.1f} s)", field="at", value=when)
        out.append(int(np.argmin(np.abs(t - when))))
    return np.array(out, int)


def odometry_to_world(data: dict[str, np.ndarray], trace: dict[str, np.ndarray], rot: np.ndarray,
                      trans: np.ndarray) -> np.ndarray:
    """Per snapshot, the rigid frame (x, y, theta) taking odometry-frame points to world
    ones: through the navigator's map pose at that step (the trace's row of the same time)
    and the run's map-to-world fit ``rot``, ``trans`` (:func:`delivery_trace.map_to_world`).
    Where the map pose is wrong (a lost track) the view lands wrong on the floor, as the
    navigator saw it."""
    rows = np.searchsorted(trace["t"], data["t"] - 1e-6)
    rows = np.clip(rows, 0, len(trace["t"]) - 1)
    if not np.allclose(trace["t"][rows], data["t"], atol=1e-6):
        raise UsageError("the inspection's steps are not in the trace (another run?)", field="t",
                         value=float(data["t"][0]))
    o, m = data["pose"], np.column_stack([trace["map_x"][rows], trace["map_y"][rows], trace["map_th"][rows]])
    turn = m[:, 2] - o[:, 2]                                  # odometry -> map: turn, then shift
    c, s = np.cos(turn), np.sin(turn)
    shift = m[:, :2] - np.column_stack([c * o[:, 0] - s * o[:, 1], s * o[:, 0] + c * o[:, 1]])
    world_shift = shift @ rot.T + trans
    return np.column_stack([world_shift, turn + np.arctan2(rot[1, 0], rot[0, 0])])


def _moved(points: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Points (N, 2) in ``frame`` (x, y, theta) -> (N, 2) outside it."""
    from tasks.agents.scan_tracking import transform

    return transform(np.asarray(frame, float)[None], np.asarray(points, float).reshape(-1, 2))[0]


def plot_local_views(data: dict[str, np.ndarray], times_s, path: str | Path, half_m: float = 5.0,
                     frames: np.ndarray | None = None, plan=None) -> Path:
    """One panel per time: the evidence grid (dark: obstacle evidence, black above the
    planner's threshold), the map route (orange), the local path (blue), the blocked zones
    (red circles) and the robot, ``half_m`` around it; in the odometry frame, or with
    ``frames`` (:func:`odometry_to_world`) on the floor, its walls (``plan``) in light blue
    beneath."""
    from matplotlib.transforms import Affine2D

    from benchmarks.harness.fileio import save_figure_atomic
    from benchmarks.harness.plotting import pyplot

    plt = pyplot()
    steps = steps_at(data, times_s)
    from benchmarks.diagnostics.delivery_trace import floor_obstacles

    walls = floor_obstacles(plan) if plan is not None and frames is not None else None
    res, occ = float(data["resolution"]), float(data["occupied"])
    cols = min(4, len(steps))
    rows = int(np.ceil(len(steps) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    t0 = data["t"][0]
    for ax, k in zip(axes.ravel(), steps):
        frame = frames[k] if frames is not None else np.zeros(3)
        if walls is not None:
            ax.imshow(np.ma.masked_where(~walls[0], np.ones(walls[0].shape)), cmap="Blues", vmin=0, vmax=3,
                      origin="lower", extent=walls[1])
        ev = data["evidence"][k].astype(float) / EVIDENCE_SCALE
        n = ev.shape[0]
        ox, oy = data["origin"][k]
        alpha = np.clip(ev / max(occ, 1e-9), 0.0, 1.0)  # only evidence of obstacles is drawn
        image = ax.imshow(np.where(ev > occ, 0.0, 0.45), cmap="gray", origin="lower", vmin=0, vmax=1, alpha=alpha,
                          extent=(ox, ox + n * res, oy, oy + n * res))
        image.set_transform(Affine2D().rotate(frame[2]).translate(frame[0], frame[1]) + ax.transData)
        route, local = _moved(data["route"][k], frame), _moved(data["local_path"][k], frame)
        ax.plot(route[:, 0], route[:, 1], ".-", color="tab:orange", ms=3, lw=1.0, label="map route")
        ax.plot(local[:, 0], local[:, 1], "-", color="tab:blue", lw=1.4, label="local path")
        zones = data["zones"][k]
        zones = zones[np.isfinite(zones[:, 0])]
        for (zx, zy), zr in zip(_moved(zones[:, :2], frame), zones[:, 2]):
            ax.add_patch(plt.Circle((zx, zy), zr, color="tab:red", fill=False, lw=0.8))
        x, y = _moved(data["pose"][k][None, :2], frame)[0]
        th = data["pose"][k][2] + frame[2]
        ax.plot(x, y, "o", color="tab:green", ms=6)
        ax.arrow(x, y, 0.5 * np.cos(th), 0.5 * np.sin(th), width=0.03, color="tab:green")
        ax.set_xlim(x - half_m, x + half_m)
        ax.set_ylim(y - half_m, y + half_m)
        ax.set_aspect("equal")
        ax.set_title(f"{data['t'][k] - t0:.1f} s (truth {data['truth'][k][0]:.1f}, {data['truth'][k][1]:.1f})",
                     fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(steps):]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7, loc="upper left")
    where = "on the floor, through the navigator's map pose" if frames is not None else "odometry frame"
    fig.suptitle(f"delivery {int(data['delivery'])}: the local planner's view ({where})")
    out = save_figure_atomic(fig, path)
    plt.close(fig)
    return out
