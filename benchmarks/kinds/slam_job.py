"""Run the RatSLAM stack over recorded data and score it: the work behind ``ratsim slam``.

Sources: a simulator log directory (read with :class:`sim.logs.LogReader`: wheel odometry,
camera images, ground truth), a video file or an image folder (with an odometry CSV
``t,v,omega``, or visual odometry without one, and optionally a TUM ground truth).
Outputs in ``out_dir``: ``metrics.json``, ``trajectory.tum`` (the active experience's final
map pose at each frame), ``experience_map.json``, ``map.png``, all written atomically.

Logs are checked against the SHA-256 sums in their ``meta.json`` (one extra read;
``verify=False`` skips it). Videos and image folders are scaled to ``MEDIA_ROWS`` rows
(aspect kept), the simulator camera's height on which the presets are calibrated, and
without an odometry CSV they run the ``camera_only`` preset (visual odometry from the
floor's flow). Its scale holds for a camera like the simulator's (57.8 degree horizontal
field of view, level, 0.45 m above the floor); for another camera calibrate it from a known
distance: drive ``D`` metres, read ``vo_distance_m`` in ``metrics.json`` and pass
``vo_scale = D / vo_distance_m`` (``ratsim slam --vo-scale``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np

from benchmarks.harness.errors import UsageError
from benchmarks.harness.fileio import save_figure_atomic, write_json_atomic
from ratslam.config import RatSLAMConfig, load_config
from ratslam.errors import InputError
from ratslam.evaluation import ate_rmse, dead_reckoning, false_loop_closures, umeyama
from ratslam.system import STAGES, RatSLAM
from ratslam.tum import read_tum_planar, write_tum

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".ppm", ".tif", ".tiff")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg")
REVISIT_RADIUS_M = 1.0     # a place is revisited when the robot comes within this of it ...
REVISIT_GAP_S = 60.0       # ... after at least this long away
FALSE_CLOSURE_M = 2.0      # a closure joining places further apart than this is false
MEDIA_ROWS = 48            # videos and image folders are scaled to this height (the sim camera's)
SPAN_TOLERANCE = 0.05      # odometry and images may disagree on their span by this fraction ...
SPAN_TOLERANCE_S = 1.0     # ... or by this many seconds, whichever is larger
LOG_MARKERS = ("frames.f64", "groundtruth.tum", "odometry.csv")  # files ratsim logs have (odometry.csv: with wheels)


@dataclass
class Frame:
    """One camera frame with the odometry samples (t, v, omega) that arrived since the last."""

    t: float
    image: np.ndarray
    odometry: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


# ------------------------------------------------------------------ sources
def log_frames(reader: Any, camera: str, wheel_odometry: bool) -> Iterator[Frame]:
    """Frames of a simulator log; odometry samples go with the frame they precede."""
    for f in reader:
        if camera not in f.images:
            raise UsageError(f"the log has no camera {camera!r} (has {sorted(f.images)})",
                             file=str(reader.path), field="system.camera", value=camera)
        yield Frame(float(f.t), f.images[camera], f.odometry if wheel_odometry else np.zeros((0, 3)))


def read_odometry_csv(path: str | os.PathLike) -> np.ndarray:
    """(M, 3) ``t, v, omega`` rows of an odometry CSV with header ``t,v,omega``."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise UsageError(f"cannot read: {exc.strerror}", file=str(path)) from None
    if not lines or lines[0].replace(" ", "") != "t,v,omega":
        raise UsageError("first line must be the header t,v,omega", file=str(path), field="line 1",
                         value=lines[0] if lines else "")
    rows = []
    for n, line in enumerate(lines[1:], 2):
        if not line.strip():
            continue
        try:
            row = [float(x) for x in line.split(",")]
        except ValueError:
            raise UsageError("not numbers", file=str(path), field=f"line {n}", value=line) from None
        if len(row) != 3 or not all(math.isfinite(x) for x in row):
            raise UsageError("needs three finite numbers t,v,omega", file=str(path), field=f"line {n}", value=line)
        rows.append(row)
    odo = np.asarray(rows, dtype=float).reshape(-1, 3)
    if np.any(np.diff(odo[:, 0]) < 0):
        raise UsageError("times must not go backwards", file=str(path), field="t")
    return odo


def _with_odometry(images: Iterable[tuple[float, np.ndarray]], odometry: np.ndarray | None) -> Iterator[Frame]:
    j = 0
    for t, image in images:
        if odometry is None:
            yield Frame(t, image)
            continue
        k = int(np.searchsorted(odometry[:, 0], t, side="right"))
        yield Frame(t, image, odometry[j:k])
        j = k


def _gray(image: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def _scaled(image: np.ndarray, rows: int | None) -> np.ndarray:
    """``image`` scaled to ``rows`` rows, aspect kept (area averaging); None: unchanged."""
    import cv2

    if rows is None or image.shape[0] == rows:
        return image
    width = max(1, int(round(image.shape[1] * rows / image.shape[0])))
    return cv2.resize(image, (width, rows), interpolation=cv2.INTER_AREA)


def check_fps(fps: float | None) -> float | None:
    """``--fps``: None or a finite positive frame rate."""
    if fps is None:
        return None
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
        raise UsageError("must be a finite positive frame rate (frames per second)", field="--fps", value=fps)
    return float(fps)


def image_files(path: Path) -> list[Path]:
    """The images of a folder in file-name order."""
    return sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def video_info(path: Path, fps: float | None) -> tuple[float, int]:
    """(frame rate, frame count) of a video: the rate from ``fps`` or the file (10 if it has none)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise UsageError("cannot open video", file=str(path))
        file_rate = cap.get(cv2.CAP_PROP_FPS)
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    finally:
        cap.release()
    rate = fps or (file_rate if math.isfinite(file_rate) and file_rate > 0 else 10.0)
    return float(rate), max(count, 0)


def video_frames(path: Path, fps: float | None, rows: int | None = None) -> Iterator[tuple[float, np.ndarray]]:
    """(t, grayscale image) from a video file; t from the file's rate unless ``fps`` is given."""
    import cv2

    rate, _ = video_info(path, check_fps(fps))
    cap = cv2.VideoCapture(str(path))
    i = 0
    try:
        while True:
            ok, image = cap.read()
            if not ok:
                break
            yield i / rate, _scaled(_gray(image), rows)
            i += 1
    finally:
        cap.release()
    if i == 0:
        raise UsageError("no frames could be read", file=str(path))


def folder_frames(path: Path, fps: float | None, rows: int | None = None) -> Iterator[tuple[float, np.ndarray]]:
    """(t, grayscale image) from an image folder in file-name order at ``fps`` (default 10)."""
    import cv2

    files = image_files(path)
    if not files:
        raise UsageError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in the folder", file=str(path))
    rate = check_fps(fps) or 10.0
    for i, f in enumerate(files):
        image = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise UsageError("unreadable image", file=str(f))
        yield i / rate, _scaled(image, rows)


def check_odometry_span(odometry: np.ndarray, frames: int, rate: float, csv: str | os.PathLike,
                        source: str | os.PathLike) -> None:
    """The odometry must cover the images' time span (0 .. (frames - 1) / rate), within tolerance.

    A CSV of another drive, or a wrong ``--fps``, shows as spans that disagree.
    """
    if frames < 2 or not len(odometry):
        if not len(odometry):
            raise UsageError("holds no odometry rows", file=str(csv))
        return
    span = (frames - 1) / rate
    first, last = float(odometry[0, 0]), float(odometry[-1, 0])
    tol = max(SPAN_TOLERANCE_S, SPAN_TOLERANCE * span)
    if abs(last - span) > tol or first > tol:
        matching = (frames - 1) / (last - first) if last > first else float("nan")
        raise UsageError(
            f"odometry covers t = {first:.2f} .. {last:.2f} s but the {frames} images at {rate:g} frames/s "
            f"span 0 .. {span:.2f} s (source {source}); pass the right --fps"
            + (f" (these spans match at about {matching:.3g})" if math.isfinite(matching) else "")
            + " or the odometry of this recording", file=str(csv), field="t", value=[first, last])


# ------------------------------------------------------------------ running
@dataclass
class RunRecord:
    """What a run produced, frame by frame, for scoring."""

    system: RatSLAM
    frame_t: np.ndarray
    frame_experience: np.ndarray          # active experience after each frame
    experience_frame: np.ndarray          # frame in which each experience was created
    closure_frame: np.ndarray             # frame in which each loop closure happened


def run_frames(system: RatSLAM, frames: Iterable[Frame], total: int | None = None,
               progress: bool = True, desc: str = "slam") -> RunRecord:
    """Feed frames to ``system`` with a progress bar showing frames and the map size."""
    from tqdm import tqdm

    wheel = system.config.system.odometry == "wheel"
    exp_frame: list[int] = []
    closure_frame: list[int] = []
    last_t = None
    with tqdm(total=total, unit="frame", disable=not progress, desc=desc, mininterval=1.0) as bar:
        for i, frame in enumerate(frames):
            if wheel:
                for t, v, omega in frame.odometry:
                    dt = 0.0 if last_t is None else t - last_t
                    last_t = t
                    if dt > 0:
                        system.on_odometry(v, omega, dt)
            system.on_image(frame.image, frame.t)
            exp_frame += [i] * (system.n_experiences - len(exp_frame))
            closure_frame += [i] * (system.n_loop_closures - len(closure_frame))
            bar.update(1)
            if i % 50 == 0:
                bar.set_postfix(templates=system.n_templates, experiences=system.n_experiences,
                                links=system.n_links, closures=system.n_loop_closures, refresh=False)
    return RunRecord(system, np.asarray(system.frame_times), np.asarray(system.frame_experiences),
                     np.asarray(exp_frame, dtype=np.int64), np.asarray(closure_frame, dtype=np.int64))


# ------------------------------------------------------------------ scoring
def distinct_places(places: np.ndarray, radius: float) -> np.ndarray:
    """Indices of the places kept when waypoints within ``radius`` of an earlier kept one are
    merged: a route that goes out and back lists the same spot twice, and each return to it
    is one revisit, not two."""
    places = np.asarray(places, dtype=float).reshape(-1, 2)
    kept: list[int] = []
    for k, p in enumerate(places):
        if not kept or np.min(np.hypot(*(places[kept] - p).T)) > radius:
            kept.append(k)
    return np.asarray(kept, dtype=np.int64)


def place_revisits(t: np.ndarray, xy: np.ndarray, places: np.ndarray, radius: float, gap: float) -> list[tuple[int, int, int]]:
    """(place, first frame, last frame) of every return to a place after >= ``gap`` s away.

    Places are the distinct waypoints (:func:`distinct_places`); ``place`` indexes ``places``.
    A visit is a run of consecutive frames within ``radius``; a revisit is a visit that starts
    at least ``gap`` s after the previous visit ended, and its frames are that run only (not
    the excursions of later, shorter returns, where another place may be recognised).
    """
    out = []
    places = np.asarray(places, dtype=float).reshape(-1, 2)
    for k in distinct_places(places, radius):
        p = places[k]
        idx = np.flatnonzero(np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1]) <= radius)
        if idx.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(idx) > 1)
        starts = np.r_[idx[0], idx[breaks + 1]]
        ends = np.r_[idx[breaks], idx[-1]]
        away = t[starts[1:]] - t[ends[:-1]]
        out += [(k, int(a), int(b)) for a, b, w in zip(starts[1:], ends[1:], away) if w >= gap]
    return sorted(out, key=lambda e: (e[1], e[0]))


def _dead_reckoning_ate(odometry: np.ndarray, frame_t: np.ndarray, gt_xy: np.ndarray, valid: np.ndarray) -> float:
    """ATE of dead reckoning from ``odometry`` rows (t, v, omega), sampled at the frame times."""
    dr = dead_reckoning(odometry[:, 0], odometry[:, 1], odometry[:, 2])
    k = np.clip(np.searchsorted(odometry[:, 0], frame_t, side="right") - 1, 0, len(odometry) - 1)
    before = frame_t < odometry[0, 0]
    dr_xy = np.where(before[:, None], 0.0, dr[k, :2])
    return ate_rmse(dr_xy[valid], gt_xy[valid])


def visual_odometry_distance(samples: np.ndarray) -> float:
    """Distance (m) visual odometry says was driven: sum of |v| dt over its (t, v, omega) samples."""
    if len(samples) < 2:
        return 0.0
    return float(np.sum(np.abs(samples[1:, 1]) * np.diff(samples[:, 0])))


def score(rec: RunRecord, gt: np.ndarray | None, odometry: np.ndarray | None,
          places: np.ndarray | None = None) -> dict[str, float]:
    """metrics.json: counts, ATE of the map and of dead reckoning under the same alignment,
    false closures, revisits and how many were recognised, and timing."""
    s = rec.system
    stage = s.stage_ms()
    frame_ms = s.frame_ms()
    m: dict[str, float] = {
        "frames": s.frames, "templates": s.n_templates, "experiences": s.n_experiences,
        "links": s.n_links, "loop_closures": s.n_loop_closures,
        "ms_per_frame": float(np.median(frame_ms)) if frame_ms.size else 0.0,
        "ms_per_frame_mean": float(np.mean(frame_ms)) if frame_ms.size else 0.0,
        "ms_per_frame_p95": float(np.percentile(frame_ms, 95)) if frame_ms.size else 0.0,
    }
    for name in STAGES:
        m[f"ms_per_frame_{name}"] = float(np.median(stage[name])) if stage[name].size else 0.0
    if s.config.system.odometry == "visual":
        m["vo_distance_m"] = visual_odometry_distance(np.asarray(s.visual_odometry_samples, dtype=float).reshape(-1, 3))
    em = s.experience_map
    valid = rec.frame_experience >= 0
    if gt is None or not valid.any():
        return m
    m["gt_distance_m"] = float(np.hypot(*np.diff(gt[:, :2], axis=0).T).sum()) if len(gt) > 1 else 0.0
    gt_xy = gt[:, :2]
    est = em.poses[rec.frame_experience[valid], :2]
    m["ate_rmse_m"] = ate_rmse(est, gt_xy[valid])
    m["robot_pose_ate_rmse_m"] = ate_rmse(s.frame_map_poses()[valid, :2], gt_xy[valid])
    scale, rot, trans = umeyama(est, gt_xy[valid])
    m["map_scale"] = float(scale)
    used = odometry
    if s.config.system.odometry == "visual":   # "the same odometry" is then the visual odometry
        used = np.asarray(s.visual_odometry_samples, dtype=float).reshape(-1, 3)
        if odometry is not None and len(odometry):
            m["wheel_odom_ate_rmse_m"] = _dead_reckoning_ate(odometry, rec.frame_t, gt_xy, valid)
    if used is not None and len(used):
        m["odom_ate_rmse_m"] = _dead_reckoning_ate(used, rec.frame_t, gt_xy, valid)
        m["ate_ratio"] = m["ate_rmse_m"] / m["odom_ate_rmse_m"] if m["odom_ate_rmse_m"] > 0 else float("nan")
    # closures: where the robot was when it closed vs where the target experience was made
    lc = em.loop_closures
    if lc:
        now = gt_xy[rec.closure_frame[: len(lc)]]
        then = gt_xy[rec.experience_frame[[c.target for c in lc]]]
        m["false_loop_closures"] = false_loop_closures(now, then, FALSE_CLOSURE_M)
    else:
        m["false_loop_closures"] = 0
    # relocalisation onto older passes: transitions into experiences made >= gap earlier
    prev, cur = rec.frame_experience[:-1], rec.frame_experience[1:]
    jump = (prev >= 0) & (cur >= 0) & (prev != cur)
    t_made = rec.frame_t[rec.experience_frame]
    older = np.zeros_like(jump)
    older[jump] = t_made[prev[jump]] - t_made[cur[jump]] >= REVISIT_GAP_S
    frames_j = np.flatnonzero(older) + 1
    m["relocalisations"] = int(frames_j.size)
    m["false_relocalisations"] = int(np.count_nonzero(
        np.hypot(*(gt_xy[frames_j] - gt_xy[rec.experience_frame[cur[frames_j - 1]]]).T) > FALSE_CLOSURE_M)) \
        if frames_j.size else 0
    if places is not None and len(places):
        events = place_revisits(rec.frame_t, gt_xy, places, REVISIT_RADIUS_M, REVISIT_GAP_S)
        recognised = 0
        for _, a, b in events:
            exps = rec.frame_experience[a: b + 1]
            exps = exps[exps >= 0]
            made = rec.experience_frame[exps]
            old = rec.frame_t[made] <= rec.frame_t[a] - REVISIT_GAP_S
            near = np.hypot(*(gt_xy[made] - gt_xy[a: b + 1][rec.frame_experience[a: b + 1] >= 0]).T) <= FALSE_CLOSURE_M
            recognised += bool(np.any(old & near))
        m["revisits"] = len(events)
        m["revisits_recognised"] = recognised
    return m


# ------------------------------------------------------------------ outputs
def experience_map_dict(system: RatSLAM) -> dict[str, Any]:
    em = system.experience_map
    links = em.links()
    return {
        "nodes": [{"id": i, "x": float(p[0]), "y": float(p[1]), "theta": float(p[2]), "template": int(t),
                   "time": float(tm)} for i, (p, t, tm) in enumerate(zip(em.poses, em.templates, em.experience_times))],
        "links": [{"source": int(a), "target": int(b), "d": float(d), "heading": float(h), "facing": float(f),
                   "dt": float(dt), "behaviour": int(bh), "confidence": float(c)}
                  for a, b, d, h, f, dt, bh, c in zip(links["src"], links["dst"], links["d"], links["heading"],
                                                      links["facing"], links["dt"], links["behaviour"],
                                                      links["confidence"])],
        "loop_closures": [{"time": c.time, "source": c.source, "target": c.target} for c in em.loop_closures],
    }


def plot_map(system: RatSLAM, rec: RunRecord, gt: np.ndarray | None, path: Path, title: str) -> None:
    """The experience map (similarity-aligned onto ground truth when there is one) over the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    em = system.experience_map
    poses = em.poses[:, :2]
    valid = rec.frame_experience >= 0
    fig, ax = plt.subplots(figsize=(9, 6))
    if gt is not None and valid.sum() >= 2 and len(poses):
        s, r, t = umeyama(poses[rec.frame_experience[valid]], gt[valid, :2])
        poses = s * poses @ r.T + t
        ax.plot(gt[:, 0], gt[:, 1], color="0.75", lw=2.5, label="ground truth", zorder=1)
    links = em.links()
    if len(links["src"]):
        segs = np.stack([poses[links["src"]], poses[links["dst"]]], axis=1)
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(segs, colors="tab:blue", linewidths=0.6, zorder=2, label="links"))
    if len(poses):
        ax.scatter(poses[:, 0], poses[:, 1], s=4, color="tab:green", zorder=3, label="experiences")
    for c in em.loop_closures:
        ax.plot(*np.stack([poses[c.source], poses[c.target]]).T, color="tab:red", lw=1.0, zorder=4)
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    save_figure_atomic(fig, path)
    plt.close(fig)


def write_outputs(rec: RunRecord, metrics: Mapping[str, float], gt: np.ndarray | None, out_dir: Path,
                  title: str) -> None:
    system = rec.system
    out_dir.mkdir(parents=True, exist_ok=True)
    valid = rec.frame_experience >= 0
    poses = system.experience_map.poses[rec.frame_experience[valid]] if valid.any() else np.zeros((0, 3))
    write_tum(out_dir / "trajectory.tum", rec.frame_t[valid], poses)
    write_json_atomic(out_dir / "experience_map.json", experience_map_dict(system))
    write_json_atomic(out_dir / "metrics.json", {k: _json_number(v) for k, v in metrics.items()})
    plot_map(system, rec, gt, out_dir / "map.png", title)


def _json_number(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    v = float(v)
    return v if math.isfinite(v) else None


# ------------------------------------------------------------------ entry points
def _config(preset: str | None, config_file: str | os.PathLike | None,
            overrides: Mapping[str, Any] | None) -> RatSLAMConfig:
    return load_config(preset or "indoor", config_file, overrides)


def _with_vo_scale(config: RatSLAMConfig, vo_scale: float | None) -> RatSLAMConfig:
    """Multiply visual odometry's translation scale (floor_scale or vtrans_scaling) by ``vo_scale``."""
    import dataclasses

    if vo_scale is None:
        return config
    if isinstance(vo_scale, bool) or not isinstance(vo_scale, (int, float)) or not math.isfinite(vo_scale) \
            or vo_scale <= 0:
        raise UsageError("must be a finite positive factor (known distance / vo_distance_m)", field="--vo-scale",
                         value=vo_scale)
    if config.system.odometry != "visual":
        raise UsageError("scales visual odometry, which this run does not use (it has wheel odometry)",
                         field="--vo-scale", value=vo_scale)
    vo = config.visual_odometry
    key = "floor_scale" if vo.translation == "floor_flow" else "vtrans_scaling"
    vo = dataclasses.replace(vo, **{key: getattr(vo, key) * float(vo_scale)})
    return dataclasses.replace(config, visual_odometry=vo)


def _route_places(floor: str | None, route: str | None) -> np.ndarray | None:
    """The waypoints of the log's route, from its floor plan (for counting revisits)."""
    if not floor:
        return None
    from sim.errors import FloorPlanError
    from sim.floorplan import resolve_floorplan_path

    try:
        data = json.loads(Path(resolve_floorplan_path(floor)).read_text())
    except (FloorPlanError, OSError, ValueError):  # a floor not found here (generated, elsewhere): no revisit counts
        return None
    for r in data.get("routes", []):
        if route is None or r.get("name") == route:
            return np.asarray(r["waypoints"], dtype=float)
    return None


def check_out_dir(out_dir: str | os.PathLike) -> Path:
    """``--out`` must be a folder, or creatable as one, checked before any work (created at the end)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError("is a file: --out names the folder for metrics.json, trajectory.tum, experience_map.json "
                         "and map.png", field="--out", value=str(out))
    above = out
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise UsageError(f"cannot be created: {above} is a file", field="--out", value=str(out))
    if not os.access(above, os.W_OK | os.X_OK):
        raise UsageError(f"cannot be written: no permission in {above}", field="--out", value=str(out))
    return out


def run_slam_on_log(log_dir: str | os.PathLike, out_dir: str | os.PathLike, preset: str | None = "indoor",
                    config_overrides: Mapping[str, Any] | None = None, config_file: str | os.PathLike | None = None,
                    progress: bool = False, verify: bool = True, vo_scale: float | None = None) -> dict[str, float]:
    """Run the stack over a simulator log, write the outputs to ``out_dir``, return the metrics.

    ``verify`` checks every file's SHA-256 against meta.json first (one extra read).
    """
    from sim.logs import LogReader

    config = _with_vo_scale(_config(preset, config_file, config_overrides), vo_scale)
    out = check_out_dir(out_dir)
    reader = LogReader(log_dir, verify=verify)
    gt_rows = reader.groundtruth()
    gt = np.column_stack([gt_rows[:, 1], gt_rows[:, 2], np.zeros(len(gt_rows))])
    wheel = config.system.odometry == "wheel"
    if wheel and not reader.has_odometry:
        raise UsageError("this log has no wheel odometry (a camera-only recording, such as the suburb's car); "
                         "run it with --preset camera_only (visual odometry from the images)",
                         file=str(log_dir), field="--preset", value=preset)
    odometry = reader.odometry() if reader.has_odometry else None
    system = RatSLAM(config)
    rec = run_frames(system, log_frames(reader, config.system.camera, wheel), total=len(reader),
                     progress=progress, desc=f"slam {Path(log_dir).name}")
    places = _route_places(reader.meta.get("floor"), reader.meta.get("route"))
    metrics = score(rec, gt, odometry, places)
    write_outputs(rec, metrics, gt, out, f"{Path(log_dir).name}: {config.local_view.matcher} matcher")
    return metrics


def media_preset(preset: str | None, odometry_csv: str | os.PathLike | None) -> str:
    """The preset for a video or image folder: as given, else indoor with an odometry CSV and
    camera_only (visual odometry from the floor's flow, calibrated scale) without one."""
    if preset is not None:
        return preset
    return "indoor" if odometry_csv is not None else "camera_only"


def run_slam_on_media(source: str | os.PathLike, out_dir: str | os.PathLike, preset: str | None = None,
                      config_overrides: Mapping[str, Any] | None = None, config_file: str | os.PathLike | None = None,
                      odometry_csv: str | os.PathLike | None = None, groundtruth: str | os.PathLike | None = None,
                      fps: float | None = None, progress: bool = False, vo_scale: float | None = None,
                      rows: int | None = MEDIA_ROWS) -> dict[str, float]:
    """Run the stack over a video file or an image folder (data from outside the simulator).

    With ``odometry_csv`` the wheel odometry drives path integration (its time span must
    match the images'); without it the images do (visual odometry, preset camera_only
    unless ``preset`` is given). Frames are scaled to ``rows`` rows (None: as they are).
    ``groundtruth`` (TUM) enables the accuracy metrics.
    """
    source = Path(source)
    fps = check_fps(fps)
    overrides = dict(config_overrides or {})
    if odometry_csv is None:
        system_over = dict(overrides.get("system", {}))
        system_over["odometry"] = "visual"
        overrides["system"] = system_over
    config = _with_vo_scale(_config(media_preset(preset, odometry_csv), config_file, overrides), vo_scale)
    if source.is_dir():
        files = image_files(source)
        if not files:
            raise UsageError(describe_folder(source), file=str(source))
        rate, count = fps or 10.0, len(files)
        images = folder_frames(source, fps, rows)
    elif source.is_file() and source.suffix.lower() in VIDEO_SUFFIXES:
        rate, count = video_info(source, fps)
        images = video_frames(source, fps, rows)
    elif source.is_file():
        raise UsageError(f"not a video file ({', '.join(VIDEO_SUFFIXES)}), image folder or log directory",
                         file=str(source))
    else:
        raise UsageError("no such file or folder", file=str(source))
    odometry = read_odometry_csv(odometry_csv) if odometry_csv is not None else None
    if odometry is not None:
        check_odometry_span(odometry, count, rate, odometry_csv, source)
    gt_file = None
    if groundtruth is not None:
        gt_file = read_tum_planar(groundtruth)
    out = check_out_dir(out_dir)
    system = RatSLAM(config)
    try:
        rec = run_frames(system, _with_odometry(images, odometry), total=count or None, progress=progress,
                         desc=f"slam {source.name}")
    except InputError as exc:
        raise UsageError(exc.message, file=str(source), field=exc.field, value=exc.value) from None
    gt = None
    if gt_file is not None:
        t_gt, pose_gt = gt_file
        k = np.clip(np.searchsorted(t_gt, rec.frame_t), 0, len(t_gt) - 1)
        gt = pose_gt[k]
    metrics = score(rec, gt, odometry)
    write_outputs(rec, metrics, gt, out, f"{source.name}: {config.local_view.matcher} matcher")
    return metrics


def is_log_dir(path: str | os.PathLike) -> bool:
    p = Path(path)
    return p.is_dir() and (p / "meta.json").is_file()


def describe_folder(path: Path) -> str:
    """Why a folder is neither a log nor an image folder: what it holds and what was expected."""
    entries = sorted(path.iterdir())
    expected = (f"expected a ratsim log directory (with meta.json), a folder of images ({', '.join(IMAGE_SUFFIXES)}) "
                f"or a video file")
    markers = [m for m in LOG_MARKERS if (path / m).is_file()]
    if markers or any(p.name.startswith("camera_") and p.suffix == ".u8" for p in entries):
        why = ("an unfinished recording (never renamed into place)" if ".partial-" in path.name
               else "a ratsim log whose meta.json is missing (an interrupted recording or a deleted file)")
        return f"{why}: it has {', '.join(markers or ['camera_*.u8'])} but no meta.json; {expected}"
    if not entries:
        return f"the folder is empty; {expected}"
    shown = ", ".join(p.name + ("/" if p.is_dir() else "") for p in entries[:6])
    more = f" and {len(entries) - 6} more" if len(entries) > 6 else ""
    return f"no log or images here (found {shown}{more}); {expected}"


def resolve_source(source: str | os.PathLike) -> tuple[Path, str | None]:
    """The log directory, video or image folder that ``source`` names, and a note when it was
    inferred: a folder holding exactly one log (what ``ratsim record --out DIR`` writes) means that log."""
    path = Path(source)
    if not path.exists():
        raise UsageError("no such file or folder", file=str(path))
    if not path.is_dir() or is_log_dir(path) or image_files(path):
        return path, None
    logs = sorted(p for p in path.iterdir() if is_log_dir(p))
    if len(logs) == 1:
        return logs[0], f"using the log {logs[0]} (the only one in {path})"
    if len(logs) > 1:
        names = ", ".join(p.name for p in logs[:5]) + (f" and {len(logs) - 5} more" if len(logs) > 5 else "")
        raise UsageError(f"holds {len(logs)} logs ({names}): name one of them", file=str(path))
    raise UsageError(describe_folder(path), file=str(path))


MEDIA_OPTIONS = {"odometry_csv": "--odometry", "groundtruth": "--groundtruth", "fps": "--fps"}


def run_slam(source: str | os.PathLike, out_dir: str | os.PathLike, **kwargs: Any) -> dict[str, float]:
    """Dispatch on the source: a log directory (or a folder with one log), else an image folder or a video."""
    path, _ = resolve_source(source)
    if is_log_dir(path):
        for key, flag in MEDIA_OPTIONS.items():
            value = kwargs.pop(key, None)
            if value is not None:
                raise UsageError("is only for videos and image folders: a log brings its own odometry, "
                                 "ground truth and frame times", field=flag, value=str(value))
        kwargs.pop("rows", None)
        if kwargs.get("preset") is None:
            kwargs["preset"] = "indoor"
        return run_slam_on_log(path, out_dir, **kwargs)
    kwargs.pop("verify", None)
    return run_slam_on_media(path, out_dir, **kwargs)
