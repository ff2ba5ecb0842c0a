"""The navigator's memory on disk: what a robot switched off at night keeps for the next day.

A saved state is a folder ``state-NNNNNN/`` holding ``slam.npz`` (the whole RatSLAM state,
:func:`ratslam.state_io.save_state`) and ``navigator.npz`` (the taught places, the laser
scans the tour's experiences keep, the tour's end, the navigator's clock). A folder is
written completely, under a temporary name, before the text file ``CURRENT`` is replaced
(atomically) to name it; :func:`keep_only` removes the older ones once whoever pairs its
own records with a state has written them. A process killed at any moment therefore leaves
complete states only: the one before, and perhaps the new one.

What is not kept is what a reboot loses anyway: the laser evidence grid, the route being
driven, blocked zones and the odometry frame. The robot wakes where it was switched off,
believing what it believed then (its map pose), and drives on from there.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from ratslam.atomic import atomic_open, write_text_atomic
from ratslam.errors import StateFileError

FORMAT = "ratsim-navigator-state/1"
POINTER = "CURRENT"


def save_navigator(nav, folder: str | os.PathLike, label: int) -> Path:
    """Save ``nav``'s state as ``folder/state-<label>/`` and make it the current one; returns that folder."""
    from ratslam.state_io import save_state

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    name = f"state-{int(label):06d}"
    final = folder / name
    tmp = folder / f".{name}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    save_state(nav.slam, tmp / "slam.npz")
    arrays = navigator_arrays(nav)
    with atomic_open(tmp / "navigator.npz", "wb") as fh:
        np.savez_compressed(fh, **arrays)
    _fsync_dir(tmp)
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    _fsync_dir(folder)
    write_text_atomic(folder / POINTER, name + "\n")
    return final


def state_folder(folder: str | os.PathLike, label: int) -> Path:
    """The saved state ``label`` in ``folder`` (StateFileError when it is not there)."""
    path = Path(folder) / f"state-{int(label):06d}"
    if not (path / "slam.npz").is_file() or not (path / "navigator.npz").is_file():
        raise StateFileError("no such saved state", file=str(path))
    return path


def keep_only(folder: str | os.PathLike, label: int) -> None:
    """Remove every saved state in ``folder`` but ``label`` (once whoever pairs records with it has them)."""
    keep = f"state-{int(label):06d}"
    for old in Path(folder).glob("state-*"):
        if old.name != keep:
            shutil.rmtree(old, ignore_errors=True)
    for tmp in Path(folder).glob(".state-*.tmp"):
        shutil.rmtree(tmp, ignore_errors=True)


def current_state(folder: str | os.PathLike) -> Path | None:
    """The folder ``CURRENT`` names, or None when nothing was saved yet."""
    pointer = Path(folder) / POINTER
    if not pointer.is_file():
        return None
    name = pointer.read_text().strip()
    path = Path(folder) / name
    if not name.startswith("state-") or not path.is_dir():
        raise StateFileError("names no saved state", file=str(pointer), field="CURRENT", value=name)
    return path


def load_navigator(nav, state: str | os.PathLike) -> None:
    """Restore a freshly built navigator ``nav`` (same places, laser and settings) from a saved state folder."""
    from ratslam.state_io import load_state

    state = Path(state)
    slam = load_state(state / "slam.npz")
    path = state / "navigator.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise StateFileError("no such file", file=str(path)) from None
    except (OSError, ValueError, EOFError) as exc:
        raise StateFileError(f"not a navigator state file ({exc})", file=str(path)) from None
    restore_navigator(nav, slam, arrays, file=str(path))


def navigator_arrays(nav) -> dict[str, np.ndarray]:
    """The navigator's own state (beside RatSLAM's) as named arrays."""
    names = sorted(nav.places)
    header = {"format": FORMAT, "places": names, "preset": nav.config.preset, "camera": nav.config.camera,
              "tour_end_time": nav.tour_end_time, "taught_experiences": int(nav._taught_experiences),
              "time": float(nav.time), "tour_laser_closures": int(nav.tour_laser_closures),
              "retaught": int(nav.retaught)}
    arrays: dict[str, np.ndarray] = {
        "header": np.array(json.dumps(header, sort_keys=True)),
        "place_experiences": np.array([nav.places[n][0] for n in names], np.int64),
        "place_offsets": np.array([nav.places[n][1] for n in names], np.float64).reshape(-1, 2),
    }
    if nav.tracker is not None:
        points, owners = nav.tracker.reference_arrays()
        arrays["tracker_points"] = points
        arrays["tracker_owners"] = owners
        arrays["tracker_refs"] = np.array(nav.tracker.n_refs, np.int64)
        tr = nav.tracker
        arrays["tracker_estimate"] = np.array([tr.anchor, float(tr.valid), *tr.rel], np.float64)
    return arrays


def restore_navigator(nav, slam, arrays: dict[str, np.ndarray], file: str | None = None) -> None:
    """Put ``slam`` and the saved ``arrays`` into ``nav``; a state that does not fit it is a StateFileError."""
    try:
        header: dict[str, Any] = json.loads(str(arrays["header"]))
    except (KeyError, ValueError) as exc:
        raise StateFileError(f"unreadable header ({exc})", file=file, field="header") from None
    if header.get("format") != FORMAT:
        raise StateFileError(f"not a navigator state (format is not {FORMAT!r})", file=file, field="format",
                             value=header.get("format"))
    for key in ("preset", "camera"):
        if header.get(key) != getattr(nav.config, key):
            raise StateFileError(f"saved with another navigator setting (this one has {getattr(nav.config, key)!r})",
                                 file=file, field=key, value=header.get(key))
    names = list(header.get("places", []))
    exps = np.asarray(arrays.get("place_experiences", np.zeros(0)), np.int64)
    offs = np.asarray(arrays.get("place_offsets", np.zeros((0, 2))), np.float64).reshape(-1, 2)
    n_exp = slam.n_experiences
    if len(exps) != len(names) or len(offs) != len(names) or (len(exps) and not (0 <= exps.min() and exps.max() < n_exp)):
        raise StateFileError(f"taught places do not fit the map ({n_exp} experiences)", file=file,
                             field="place_experiences", value=exps.tolist())
    unknown = sorted(set(names) - set(nav.place_names))
    if unknown:
        raise StateFileError(f"taught place this navigator does not know (it knows {', '.join(nav.place_names)})",
                             file=file, field="places", value=unknown[0])
    if nav.tracker is not None:
        if "tracker_points" not in arrays:
            raise StateFileError("no laser references (saved without the scan tracker)", file=file,
                                 field="tracker_points")
        refs = int(arrays["tracker_refs"])
        if refs > n_exp:
            raise StateFileError(f"more laser references than experiences ({n_exp})", file=file,
                                 field="tracker_refs", value=refs)
        nav.tracker.load_references(np.asarray(arrays["tracker_points"], np.float64),
                                    np.asarray(arrays["tracker_owners"], np.int64), refs)
    nav.slam = slam
    pc = slam.pose_cells
    if pc.config.inject_energy != nav.config.inject_energy:  # delivering, not touring
        from dataclasses import replace

        pc.config = replace(pc.config, inject_energy=nav.config.inject_energy)
    nav.places = {n: (int(e), o.copy()) for n, e, o in zip(names, exps, offs)}
    nav._taught_experiences = int(header.get("taught_experiences", 0))
    nav._tour_end_time = header.get("tour_end_time")
    nav.time = float(header.get("time", slam.time))
    nav.tour_laser_closures = int(header.get("tour_laser_closures", 0))
    nav.retaught = int(header.get("retaught", 0))
    # it wakes believing what it believed when it was switched off: the laser track where it held,
    # else RatSLAM's own pose
    em = slam.experience_map
    if nav.tracker is not None:
        est = np.asarray(arrays.get("tracker_estimate", [-1, 0, 0, 0, 0]), np.float64)
        anchor = int(est[0])
        if est[1] > 0 and 0 <= anchor < nav.tracker.n_refs:
            nav.tracker.seed(anchor, est[2:5])
        elif 0 <= em.current < nav.tracker.n_refs:
            nav.tracker.seed(em.current, em.rel)


def _fsync_dir(path: Path) -> None:
    """Make a rename inside ``path`` durable (POSIX; a no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
