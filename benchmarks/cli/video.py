"""``ratsim video SOURCE --out FILE.mp4``: an episode as a video, the camera beside the top-down map.

SOURCE is a run folder (``ratsim run --out``; ``--seed`` picks the episode, default its first),
one episode folder of it, or a log directory (``ratsim record``; ``--slam DIR`` adds the map
that ``ratsim slam --out DIR`` made of it). The right panel shows the floor plan, the robot
where the simulator had it, its route so far (grey) and the experience map as it grew (blue
links, green experiences), fitted onto ground truth by one similarity transform.

A run keeps camera video only when its scenario asks for it: ``"params": {"video": true}``
(mapping scenarios), which stores ``camera_<name>.mp4`` in each episode folder.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from benchmarks.cli.record import parse_seed
from benchmarks.harness.errors import UsageError
from benchmarks.harness.fileio import check_output_file

PANEL_HEIGHT = 360          # pixels: both panels are drawn this tall
MAX_MAP_WIDTH = 1280        # pixels: a long floor is drawn smaller than PANEL_HEIGHT allows
PATH_COLOR = (150, 150, 150)
LINK_COLOR = (200, 90, 30)  # BGR: blue
NODE_COLOR = (60, 170, 60)
TEXT_COLOR = (255, 255, 255)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("video", help="write an mp4 of an episode: camera view beside the top-down map",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", metavar="SOURCE", help="a run folder, an episode folder or a log directory")
    p.add_argument("--out", required=True, metavar="FILE.mp4", help="the video to write")
    p.add_argument("--seed", default=None, help="run folder: the episode's seed (default: its first)")
    p.add_argument("--slam", default=None, metavar="DIR", help="log directory: the `ratsim slam --out` folder of its map")
    p.add_argument("--camera", default=None, help="the camera to show (default: forward if present, else the first)")
    p.add_argument("--every", default="1", metavar="N", help="keep every N-th frame (a shorter, faster video)")
    p.add_argument("--fps", default=None, help="frames per second of the video (default: real time over --every)")
    p.set_defaults(run=run)
    return p


@dataclass
class Episode:
    """What a video is drawn from: frame times, true poses, camera frames, the map as it grew."""

    times: np.ndarray            # (N,) s, one per frame
    poses: np.ndarray            # (N, 3) x, y, theta ground truth
    frames: Iterator[np.ndarray]  # camera images, one per frame
    plan: object                 # sim.floorplan.FloorPlan
    nodes: np.ndarray            # (M, 3) x, y, time of each experience, in ground-truth coordinates
    links: np.ndarray            # (L, 2) node indices
    name: str


def _positive_int(text: str, option: str) -> int:
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise UsageError("must be a positive integer", field=option, value=text) from None
    if value < 1:
        raise UsageError("must be a positive integer", field=option, value=value)
    return value


def _positive_float(text: str, option: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise UsageError("must be a positive number", field=option, value=text) from None
    if not (math.isfinite(value) and value > 0):
        raise UsageError("must be a finite positive number", field=option, value=text)
    return value


def _truth(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from ratslam.tum import read_tum_planar

    if not path.is_file():
        raise UsageError("missing: the episode's ground truth", file=str(path))
    t, pose = read_tum_planar(path)
    return np.asarray(t, float), np.asarray(pose, float)


def _map(folder: Path | None, times: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Experience nodes (x, y, time) and links, similarity-fitted onto ground truth via trajectory.tum."""
    if folder is None:
        return np.zeros((0, 3)), np.zeros((0, 2), np.int64)
    from ratslam.evaluation import umeyama
    from ratslam.tum import read_tum_planar

    emap_path, traj_path = folder / "experience_map.json", folder / "trajectory.tum"
    for path in (emap_path, traj_path):
        if not path.is_file():
            raise UsageError("missing: the map is drawn from experience_map.json and trajectory.tum", file=str(path))
    try:
        emap = json.loads(emap_path.read_text(encoding="utf-8"))
        nodes = np.array([[n["x"], n["y"], n["time"]] for n in emap["nodes"]], float).reshape(-1, 3)
        links = np.array([[k["source"], k["target"]] for k in emap["links"]], np.int64).reshape(-1, 2)
    except (ValueError, KeyError, TypeError) as exc:
        raise UsageError(f"not an experience map ({exc})", file=str(emap_path)) from None
    t_est, est = read_tum_planar(traj_path)
    if len(t_est) >= 2 and len(nodes):
        k = np.clip(np.searchsorted(times, t_est), 0, len(times) - 1)
        scale, rot, shift = umeyama(np.asarray(est)[:, :2], truth[k, :2])
        nodes[:, :2] = scale * nodes[:, :2] @ rot.T + shift
    return nodes, links


def _video_frames(path: Path) -> Iterator[np.ndarray]:
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise UsageError("cannot open video", file=str(path))
    try:
        while True:
            ok, image = cap.read()
            if not ok:
                return
            yield image
    finally:
        cap.release()


def _log_frames(images: np.ndarray) -> Iterator[np.ndarray]:
    import cv2

    for image in images:
        image = np.asarray(image)
        yield cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)


def _pick_camera(names: list[str], camera: str | None, where: Path) -> str:
    if not names:
        raise UsageError("has no camera stream: a mapping scenario keeps one with \"params\": {\"video\": true}",
                         file=str(where))
    if camera is None:
        return "forward" if "forward" in names else names[0]
    if camera not in names:
        raise UsageError(f"no such camera here (have {', '.join(names)})", field="--camera", value=camera)
    return camera


def episode_from_run(folder: Path, camera: str | None) -> Episode:
    """An episode folder of a run: camera_<name>.mp4, groundtruth.tum, floorplan.json and the map files."""
    from sim.floorplan import load_floorplan

    names = sorted(p.stem[len("camera_"):] for p in folder.glob("camera_*.mp4"))
    name = _pick_camera(names, camera, folder)
    times, poses = _truth(folder / "groundtruth.tum")
    plan_path = folder / "floorplan.json"
    if not plan_path.is_file():
        raise UsageError("missing: the episode's floor plan", file=str(plan_path))
    has_map = (folder / "experience_map.json").is_file()
    nodes, links = _map(folder if has_map else None, times, poses)
    return Episode(times, poses, _video_frames(folder / f"camera_{name}.mp4"), load_floorplan(plan_path), nodes, links,
                   folder.name)


def episode_from_log(log: Path, slam: Path | None, camera: str | None) -> Episode:
    """A log directory (camera images, ground truth, its floor by name) and optionally its SLAM output."""
    from sim.floorplan import load_floorplan
    from sim.logs import LogReader

    reader = LogReader(log, verify=False)
    name = _pick_camera(sorted(reader.cameras), camera, log)
    gt = reader.groundtruth()
    times = gt[:, 0]
    poses = np.column_stack([gt[:, 1], gt[:, 2], 2.0 * np.arctan2(gt[:, 6], gt[:, 7])])
    floor = reader.meta.get("floor")
    try:
        plan = load_floorplan(floor)
    except Exception:  # noqa: BLE001 - any failure means the same thing here
        raise UsageError("the log's floor is not a built-in floor plan or a file here", file=str(log / "meta.json"),
                         field="floor", value=floor) from None
    if slam is not None and not Path(slam).is_dir():
        raise UsageError("not a folder (give the `ratsim slam --out` folder)", field="--slam", value=str(slam))
    nodes, links = _map(None if slam is None else Path(slam), times, poses)
    return Episode(times, poses, _log_frames(reader.images(name)), plan, nodes, links, log.name)


def resolve(source: str, seed: str | None, slam: str | None, camera: str | None) -> Episode:
    """The episode SOURCE names (see the module doc)."""
    path = Path(source)
    if not path.exists():
        raise UsageError("no such folder", file=str(path))
    if (path / "meta.json").is_file():
        return episode_from_log(path, None if slam is None else Path(slam), camera)
    if slam is not None:
        raise UsageError("is only for a log directory (a run's episodes hold their map)", field="--slam", value=slam)
    if (path / "episode.json").is_file():
        return episode_from_run(path, camera)
    episodes = path / "episodes"
    if not episodes.is_dir():
        raise UsageError("not a run folder (no episodes/), an episode folder (no episode.json) or a log directory "
                         "(no meta.json)", file=str(path))
    if seed is not None:
        folder = episodes / f"seed-{parse_seed(seed):04d}"
        if not (folder / "episode.json").is_file():
            have = sorted(p.name for p in episodes.glob("seed-*") if (p / "episode.json").is_file())
            raise UsageError(f"no finished episode of this seed (have {', '.join(have) or 'none'})",
                             field="--seed", value=seed)
        return episode_from_run(folder, camera)
    finished = sorted(p for p in episodes.glob("seed-*") if (p / "episode.json").is_file())
    if not finished:
        raise UsageError("no finished episode in this run", file=str(episodes))
    return episode_from_run(finished[0], camera)


def _map_panel(plan, height: int):
    from sim.floorplot import render_topdown

    xmin, ymin, xmax, ymax = plan.bounds
    margin = 0.5
    px = min(height / (ymax - ymin + 2 * margin), MAX_MAP_WIDTH / (xmax - xmin + 2 * margin))
    base, tf = render_topdown(plan, px, margin=margin, show_people=False)
    return np.ascontiguousarray(base[:, :, ::-1]), tf  # RGB -> BGR for OpenCV


def compose(episode: Episode, out: Path, every: int = 1, fps: float | None = None) -> tuple[Path, int]:
    """Write the video atomically; returns its path and the number of frames written."""
    import cv2

    from sim.floorplot import draw_robot

    base, tf = _map_panel(episode.plan, PANEL_HEIGHT)
    map_h, map_w = base.shape[:2]
    dt = float(np.median(np.diff(episode.times))) if len(episode.times) > 1 else 0.1
    rate = fps or max(1.0, 1.0 / (dt * every))
    path_px = tf.points(episode.poses[:, :2]).astype(np.int32)
    node_px = tf.points(episode.nodes[:, :2]).astype(np.int32) if len(episode.nodes) else np.zeros((0, 2), np.int32)
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.tmp.mp4")
    writer = None
    written = 0
    try:
        for i, image in enumerate(episode.frames):
            if i >= len(episode.times):
                break
            if i % every:
                continue
            scale = PANEL_HEIGHT / image.shape[0]
            interp = cv2.INTER_NEAREST if scale >= 1 else cv2.INTER_AREA
            cam = cv2.resize(image, (max(1, int(round(image.shape[1] * scale))), PANEL_HEIGHT), interpolation=interp)
            panel = base.copy()
            if i:
                cv2.polylines(panel, [path_px[: i + 1]], False, PATH_COLOR, 2, cv2.LINE_AA)
            t = episode.times[i]
            if len(node_px):
                made = episode.nodes[:, 2] <= t + 1e-9
                if len(episode.links):
                    shown = made[episode.links[:, 0]] & made[episode.links[:, 1]]
                    for a, b in episode.links[shown]:
                        cv2.line(panel, tuple(node_px[a]), tuple(node_px[b]), LINK_COLOR, 1, cv2.LINE_AA)
                for u, v in node_px[made]:
                    cv2.circle(panel, (int(u), int(v)), 2, NODE_COLOR, -1, cv2.LINE_AA)
            draw_robot(panel, tf, episode.poses[i], color=(30, 30, 220))
            frame = np.concatenate([cam, panel], axis=1)
            text = f"{episode.name}  t = {t:6.1f} s  experiences {int((episode.nodes[:, 2] <= t).sum())}"
            cv2.putText(frame, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, TEXT_COLOR, 1, cv2.LINE_AA)
            h, w = frame.shape[:2]
            frame = frame[: h - h % 2, : w - w % 2]  # even sizes for the encoder
            if writer is None:
                writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), rate, (frame.shape[1], frame.shape[0]))
                if not writer.isOpened():
                    raise UsageError("this OpenCV build cannot write mp4 (mp4v)", field="--out", value=str(out))
            writer.write(np.ascontiguousarray(frame))
            written += 1
        if writer is not None:
            writer.release()
            writer = None
        if not written:
            raise UsageError("no camera frames to draw", field="SOURCE", value=episode.name)
        os.replace(tmp, out)
    finally:
        if writer is not None:
            writer.release()
        if tmp.exists():
            tmp.unlink()
    return out, written


def run(args) -> int:
    out = check_output_file(args.out, ".mp4", "an .mp4 file")
    every = _positive_int(args.every, "--every")
    fps = None if args.fps is None else _positive_float(args.fps, "--fps")
    episode = resolve(args.source, args.seed, args.slam, args.camera)
    path, frames = compose(episode, out, every, fps)
    print(f"{path} ({frames} frames)")
    return 0
