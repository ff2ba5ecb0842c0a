"""Recorded logs: a directory of plain files any tool can read, written atomically.

Layout of a log directory (format ``ratsim-log/1``)::

    meta.json          floor, seed, config (sensors, rates, noise), versions, frame count,
                       and for every file below its size and SHA-256
    groundtruth.tum    one line per frame: ``t x y z qx qy qz qw`` (TUM; z = 0, yaw-only quaternion)
    odometry.csv       header ``t,v,omega``: every noisy encoder sample (absent where the
                       vehicle has no wheel odometry, as the suburb's car: meta["odometry"] false)
    frames.f64         per-frame scalars, float64 little-endian, columns FRAME_COLUMNS
    camera_<name>.u8   raw uint8 images, frame after frame, each of meta["streams"][...]["shape"]
    laser.f32          float32 little-endian ranges, ``beams`` per frame (if a laser is fitted)
    sonar.f32          float32 little-endian ranges, one per sonar per frame (if sonar is fitted)

Read a camera stream with ``np.memmap(path, np.uint8, "r").reshape(-1, *shape)``.
The writer fills ``<dir>.partial-<pid>`` and renames it to ``<dir>`` only when complete,
so a killed run never leaves a log that looks finished. :class:`LogReader` checks sizes
(and checksums) and raises :class:`LogFormatError` naming the bad file.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import shutil
from pathlib import Path
from typing import Any, BinaryIO, Iterator

import numpy as np

from sim.errors import LogFormatError, SimError
from sim.frame import SensorFrame

FORMAT = "ratsim-log/1"
META = "meta.json"
GROUNDTRUTH = "groundtruth.tum"
ODOMETRY = "odometry.csv"
FRAMES = "frames.f64"
FRAME_COLUMNS = (
    "t", "dt", "v", "omega", "x", "y", "theta", "collision", "clipped", "v_cmd", "omega_cmd", "n_odometry",
    "ptz_pan", "ptz_tilt", "ptz_zoom", "ptz_moving",
)
_CHUNK = 1 << 20


def software_versions() -> dict[str, str]:
    """Versions that determine a log's bytes."""
    import cv2
    import mujoco

    return {"python": platform.python_version(), "mujoco": mujoco.__version__, "numpy": np.__version__, "opencv": cv2.__version__}


class _Stream:
    """One binary file being appended to, hashed as it is written."""

    def __init__(self, path: Path, dtype: str, shape: tuple[int, ...]) -> None:
        self.path = path
        self.dtype = np.dtype(dtype)
        self.shape = tuple(int(s) for s in shape)
        self.file: BinaryIO = open(path, "wb")
        self.sha = hashlib.sha256()
        self.count = 0
        self.bytes = 0

    def write(self, array: np.ndarray) -> None:
        a = np.ascontiguousarray(array, dtype=self.dtype)
        if a.shape != self.shape:
            raise SimError("frame of the wrong shape for its log stream", file=self.path.name, field="shape", value=a.shape)
        b = a.tobytes()
        self.file.write(b)
        self.sha.update(b)
        self.count += 1
        self.bytes += len(b)

    def close(self) -> dict[str, Any]:
        self.file.close()
        return {"dtype": self.dtype.str, "shape": list(self.shape), "count": self.count}


class LogWriter:
    """Writes frames to a log directory; ``close()`` seals it and renames it into place.

    Use as a context manager; an exception inside the block removes the partial log.
    ``meta`` is any JSON-ready dict (floor, seed, config...) stored in ``meta.json``.
    """

    def __init__(self, path: str | os.PathLike, meta: dict[str, Any], image_shapes: dict[str, tuple[int, ...]],
                 laser_beams: int | None = None, sonar_count: int | None = None, overwrite: bool = False,
                 odometry: bool = True) -> None:
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise SimError("log directory already exists (choose another --out or overwrite)", file=self.path)
        self.overwrite = overwrite
        self.tmp = self.path.with_name(f"{self.path.name}.partial-{os.getpid()}")
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        self.tmp.mkdir(parents=True)
        self.streams: dict[str, _Stream] = {}
        self._text: dict[str, Any] = {}
        try:
            self.meta = dict(meta)
            if not odometry:
                self.meta["odometry"] = False  # no odometry.csv (nothing is faked); logs with odometry omit the key
            self.streams[FRAMES] = _Stream(self.tmp / FRAMES, "<f8", (len(FRAME_COLUMNS),))
            self.cameras = dict(image_shapes)
            for name, shape in self.cameras.items():
                self.streams[f"camera_{name}.u8"] = _Stream(self.tmp / f"camera_{name}.u8", "|u1", shape)
            if laser_beams:
                self.streams["laser.f32"] = _Stream(self.tmp / "laser.f32", "<f4", (laser_beams,))
            if sonar_count:
                self.streams["sonar.f32"] = _Stream(self.tmp / "sonar.f32", "<f4", (sonar_count,))
            self._text[GROUNDTRUTH] = open(self.tmp / GROUNDTRUTH, "w", newline="\n")
            if odometry:
                self._text[ODOMETRY] = open(self.tmp / ODOMETRY, "w", newline="\n")
                self._text[ODOMETRY].write("t,v,omega\n")
        except BaseException:  # an error or an interrupt while opening: leave no partial folder behind
            self.abort()
            raise
        self.frames = 0
        self.odometry_samples = 0
        self.closed = False

    def write(self, frame: SensorFrame) -> None:
        """Append one frame (its images must match the declared cameras)."""
        if self.closed:
            raise SimError("log already closed", file=self.path)
        ptz = frame.ptz if frame.ptz is not None else (math.nan,) * 4
        row = np.array([frame.t, frame.dt, frame.v, frame.omega, frame.x, frame.y, frame.theta, float(frame.collision),
                        float(frame.clipped), frame.v_cmd, frame.omega_cmd, len(frame.odometry), *ptz], float)
        self.streams[FRAMES].write(row)
        for name in self.cameras:
            self.streams[f"camera_{name}.u8"].write(frame.images[name])
        if "laser.f32" in self.streams:
            self.streams["laser.f32"].write(frame.laser)
        if "sonar.f32" in self.streams:
            self.streams["sonar.f32"].write(frame.sonar)
        qz, qw = math.sin(frame.theta / 2) + 0.0, math.cos(frame.theta / 2) + 0.0  # + 0.0: no '-0'
        self._text[GROUNDTRUTH].write(f"{frame.t:.6f} {frame.x:.6f} {frame.y:.6f} 0.000000 0.000000 0.000000 {qz:.9f} {qw:.9f}\n")
        odo = self._text.get(ODOMETRY)
        if odo is None and len(frame.odometry):
            raise SimError("this log has no odometry, but the frame carries odometry samples", file=self.path,
                           field="odometry", value=len(frame.odometry))
        for t, v, w in frame.odometry:
            odo.write(f"{t:.6f},{v:.9f},{w:.9f}\n")
        self.odometry_samples += len(frame.odometry)
        self.frames += 1

    def close(self) -> Path:
        """Seal the log: write meta.json with sizes and checksums, then rename into place."""
        if self.closed:
            return self.path
        streams = {name: s.close() for name, s in self.streams.items()}
        for f in self._text.values():
            f.close()
        files = {}
        for p in sorted(self.tmp.iterdir()):
            files[p.name] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
        meta = {
            "format": FORMAT,
            **self.meta,
            "frame_count": self.frames,
            "odometry_samples": self.odometry_samples,
            "frame_columns": list(FRAME_COLUMNS),
            "cameras": {k: list(v) for k, v in self.cameras.items()},
            "streams": streams,
            "files": files,
        }
        tmp_meta = self.tmp / (META + ".tmp")
        tmp_meta.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        os.replace(tmp_meta, self.tmp / META)
        if self.path.exists() and self.overwrite:
            shutil.rmtree(self.path)
        os.replace(self.tmp, self.path)
        self.closed = True
        return self.path

    def abort(self) -> None:
        """Drop the partial log."""
        for s in self.streams.values():
            s.file.close()
        for f in self._text.values():
            f.close()
        shutil.rmtree(self.tmp, ignore_errors=True)
        self.closed = True

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def process_alive(pid: int) -> bool:
    """Whether a process of that id exists (one of another user counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_partials(folder: str | os.PathLike) -> list[Path]:
    """Remove ``<log>.partial-<pid>`` folders in ``folder`` whose writing process is gone.

    A recording killed with SIGKILL cannot clean up after itself; the next one into the
    same folder does. Partials of processes still running are left alone.
    """
    removed = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    for p in folder.iterdir():
        stem, sep, pid = p.name.rpartition(".partial-")
        if sep and stem and pid.isdigit() and p.is_dir() and int(pid) != os.getpid() and not process_alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(_CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


class LogReader:
    """Streams the frames of a log back in order with constant memory.

    ``verify=True`` checks every file's SHA-256 against meta.json on opening (one
    sequential read); sizes are always checked. Problems raise :class:`LogFormatError`
    naming the file.
    """

    def __init__(self, path: str | os.PathLike, verify: bool = True) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise LogFormatError("not a log directory (an unfinished recording is never renamed into place)", file=self.path)
        meta_path = self.path / META
        try:
            self.meta = json.loads(meta_path.read_text())
        except FileNotFoundError:
            raise LogFormatError("missing: the log is incomplete", file=meta_path) from None
        except (OSError, ValueError) as exc:
            raise LogFormatError(f"unreadable or corrupt JSON ({exc})", file=meta_path) from None
        if not isinstance(self.meta, dict) or self.meta.get("format") != FORMAT:
            raise LogFormatError(f"not a {FORMAT} log", file=meta_path, field="format",
                                 value=self.meta.get("format") if isinstance(self.meta, dict) else None)
        self._check_meta(meta_path)
        for name, info in self.files.items():
            p = self.path / name
            if not p.is_file():
                raise LogFormatError("missing file", file=p)
            size = p.stat().st_size
            if size != info.get("bytes"):
                raise LogFormatError(f"truncated or altered: {size} bytes, meta.json says {info.get('bytes')}", file=p, field="bytes", value=size)
            if verify and _sha256(p) != info.get("sha256"):
                raise LogFormatError("checksum mismatch: corrupt file", file=p, field="sha256")
        self._arrays: dict[str, np.ndarray] = {}
        counts = {}
        for name, info in self.streams.items():
            p = self.path / name
            if not p.is_file():
                raise LogFormatError("missing file", file=p)
            shape, dtype, count = tuple(info["shape"]), np.dtype(info["dtype"]), info["count"]
            expected = count * int(np.prod(shape)) * dtype.itemsize
            if p.stat().st_size != expected:
                raise LogFormatError(f"size {p.stat().st_size} does not match {count} frames of {shape} {dtype}",
                                     file=p, field="bytes", value=p.stat().st_size)
            counts[name] = count
            self._arrays[name] = np.memmap(p, dtype, "r", shape=(count, *shape)) if count else np.zeros((0, *shape), dtype)
        self._check_counts(counts, meta_path)
        self._check_frames()

    def _check_meta(self, meta_path: Path) -> None:
        """meta.json's fields have the types and names the reader relies on; sets frame_count,
        files, streams and cameras, or raises LogFormatError naming the field."""
        meta = self.meta

        def fail(field: str, value: Any, why: str) -> None:
            raise LogFormatError(why, file=meta_path, field=field, value=value)

        def count(field: str, value: Any) -> int:
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                fail(field, value, "must be a whole number >= 0")
            return value

        def table(field: str) -> dict:
            value = meta.get(field)
            if not isinstance(value, dict):
                fail(field, value, "missing or not an object: meta.json lacks a required field")
            for name in value:
                if name in ("", ".", "..") or "/" in name or "\\" in name:
                    fail(f"{field}.{name}", name, "must name a file inside the log directory")
            return value

        self.frame_count = count("frame_count", meta.get("frame_count"))
        self.files = table("files")
        for name, info in self.files.items():
            if not isinstance(info, dict):
                fail(f"files.{name}", info, "must be an object {bytes, sha256}")
            count(f"files.{name}.bytes", info.get("bytes"))
            if not isinstance(info.get("sha256"), str):
                fail(f"files.{name}.sha256", info.get("sha256"), "must be a hex string")
        self.streams = table("streams")
        for name, info in self.streams.items():
            where = f"streams.{name}"
            if not isinstance(info, dict):
                fail(where, info, "must be an object {shape, dtype, count}")
            shape = info.get("shape")
            if not isinstance(shape, list) or not shape or any(
                    isinstance(n, bool) or not isinstance(n, int) or n <= 0 for n in shape):
                fail(f"{where}.shape", shape, "must be a list of whole numbers > 0")
            if not isinstance(info.get("dtype"), str):
                fail(f"{where}.dtype", info.get("dtype"), "must be a numpy dtype string")
            try:
                np.dtype(info["dtype"])
            except TypeError:
                fail(f"{where}.dtype", info["dtype"], "not a numpy dtype")
            count(f"{where}.count", info.get("count"))
        if FRAMES not in self.streams:
            fail("streams", sorted(self.streams), f"lacks {FRAMES}")
        if self.streams[FRAMES]["shape"] != [len(FRAME_COLUMNS)]:
            fail(f"streams.{FRAMES}.shape", self.streams[FRAMES]["shape"], f"must be [{len(FRAME_COLUMNS)}]")
        cameras = table("cameras")
        for name, shape in cameras.items():
            key = f"camera_{name}.u8"
            if key not in self.streams or self.streams[key]["shape"] != shape:
                fail(f"cameras.{name}", shape, f"needs a stream {key} of the same shape")
        self.cameras = {k: tuple(v) for k, v in cameras.items()}
        columns = meta.get("frame_columns")
        if not isinstance(columns, list) or tuple(columns) != FRAME_COLUMNS:
            fail("frame_columns", columns, "unknown frame columns")
        if not isinstance(meta.get("odometry", True), bool):
            fail("odometry", meta.get("odometry"), "must be true or false")

    def _check_counts(self, counts: dict[str, int], meta_path: Path) -> None:
        """Every stream holds ``frame_count`` frames; name the odd one out (or meta.json's count)."""
        wrong = {name: c for name, c in counts.items() if c != self.frame_count}
        if not wrong:
            return
        if len(set(counts.values())) == 1:  # the streams agree with each other: the count is wrong
            raise LogFormatError(f"every stream holds {next(iter(counts.values()))} frames", file=meta_path,
                                 field="frame_count", value=self.frame_count)
        name, count = next(iter(wrong.items()))
        raise LogFormatError(f"holds {count} frames, meta.json's frame_count is {self.frame_count}",
                             file=self.path / name, field=f"streams.{name}.count", value=count)

    def _check_frames(self) -> None:
        """The per-frame scalars are finite (the PTZ columns may be NaN: no PTZ head; so may v and
        omega in a log without odometry: nothing measured them)."""
        frames = self._arrays.get(FRAMES)
        if frames is None or not len(frames):
            return
        n = FRAME_COLUMNS.index("ptz_pan")
        bad = ~np.isfinite(np.asarray(frames[:, :n]))
        if not self.has_odometry:
            bad[:, [FRAME_COLUMNS.index("v"), FRAME_COLUMNS.index("omega")]] = False
        if bad.any():
            i, j = (int(k) for k in np.argwhere(bad)[0])
            raise LogFormatError(f"not a finite number at frame {i}", file=self.path / FRAMES, field=FRAME_COLUMNS[j],
                                 value=float(frames[i, j]))

    def __len__(self) -> int:
        return self.frame_count

    @property
    def floor(self) -> str | None:
        return self.meta.get("floor")

    @property
    def seed(self) -> int | None:
        return self.meta.get("seed")

    def images(self, camera: str) -> np.ndarray:
        """All images of one camera as a read-only memmap (N, H, W[, 3])."""
        key = f"camera_{camera}.u8"
        if key not in self._arrays:
            raise LogFormatError(f"no camera of that name (have {sorted(self.cameras)})", file=self.path / META, field="cameras", value=camera)
        return self._arrays[key]

    @property
    def laser(self) -> np.ndarray | None:
        """All laser scans (N, beams) float32, memory-mapped; None if no laser."""
        return self._arrays.get("laser.f32")

    def groundtruth(self) -> np.ndarray:
        """Ground-truth trajectory (N, 8) ``t x y z qx qy qz qw`` from groundtruth.tum."""
        return self._read_table(GROUNDTRUTH, 8, header=None)

    @property
    def has_odometry(self) -> bool:
        """Whether the log holds wheel odometry (older logs always do)."""
        return bool(self.meta.get("odometry", True))

    def odometry(self) -> np.ndarray:
        """All odometry samples (M, 3) ``t, v, omega`` from odometry.csv; none in a log without odometry."""
        if not self.has_odometry:
            return np.zeros((0, 3))
        return self._read_table(ODOMETRY, 3, header="t,v,omega")

    def _read_table(self, name: str, ncols: int, header: str | None) -> np.ndarray:
        rows = list(self._iter_table(name, ncols, header))
        return np.asarray(rows, float).reshape(-1, ncols)

    def _iter_table(self, name: str, ncols: int, header: str | None) -> Iterator[list[float]]:
        p = self.path / name
        sep = "," if header is not None else None
        try:
            yield from self._table_rows(p, ncols, header, sep)
        except OSError as exc:
            raise LogFormatError(f"cannot read ({exc.strerror or exc})", file=p) from None
        except UnicodeDecodeError as exc:
            raise LogFormatError(f"not text (byte {exc.start}: {exc.reason})", file=p) from None

    @staticmethod
    def _table_rows(p: Path, ncols: int, header: str | None, sep: str | None) -> Iterator[list[float]]:
        with open(p, encoding="utf-8") as f:
            if header is not None:
                first = f.readline().strip()
                if first != header:
                    raise LogFormatError(f"bad header, expected {header!r}", file=p, field="header", value=first)
            for lineno, line in enumerate(f, start=2 if header else 1):
                parts = line.strip().split(sep)
                if len(parts) != ncols:
                    raise LogFormatError(f"line {lineno}: expected {ncols} values", file=p, field=f"line {lineno}", value=line.strip())
                try:
                    row = [float(x) for x in parts]
                except ValueError:
                    raise LogFormatError(f"line {lineno}: not numbers", file=p, field=f"line {lineno}", value=line.strip()) from None
                if not all(math.isfinite(x) for x in row):
                    raise LogFormatError(f"line {lineno}: not finite numbers", file=p, field=f"line {lineno}", value=line.strip())
                yield row

    def frame(self, i: int) -> SensorFrame:
        """Frame ``i`` (without its per-sample odometry rows; use ``iter`` for those)."""
        return self._make_frame(i, np.zeros((0, 3)))

    def _make_frame(self, i: int, odo: np.ndarray) -> SensorFrame:
        row = self._arrays[FRAMES][i]
        c = dict(zip(FRAME_COLUMNS, row.tolist()))
        ptz = None if math.isnan(c["ptz_pan"]) else np.array([c["ptz_pan"], c["ptz_tilt"], c["ptz_zoom"], c["ptz_moving"]])
        laser = self._arrays.get("laser.f32")
        sonar = self._arrays.get("sonar.f32")
        return SensorFrame(
            t=c["t"], dt=c["dt"], v=c["v"], omega=c["omega"],
            images={name: np.asarray(self._arrays[f"camera_{name}.u8"][i]) for name in self.cameras},
            laser=None if laser is None else np.asarray(laser[i]), sonar=None if sonar is None else np.asarray(sonar[i]),
            ptz=ptz, x=c["x"], y=c["y"], theta=c["theta"], collision=bool(c["collision"]), clipped=bool(c["clipped"]),
            v_cmd=c["v_cmd"], omega_cmd=c["omega_cmd"], odometry=odo,
        )

    def __iter__(self) -> Iterator[SensorFrame]:
        """Frames in order, each with its odometry samples; memory stays constant."""
        odo_rows = self._iter_table(ODOMETRY, 3, header="t,v,omega") if self.has_odometry else iter(())
        counts = self._arrays[FRAMES][:, FRAME_COLUMNS.index("n_odometry")]
        for i in range(self.frame_count):
            n = int(counts[i])
            try:
                odo = np.array([next(odo_rows) for _ in range(n)], float).reshape(-1, 3)
            except StopIteration:
                raise LogFormatError("fewer odometry samples than frames need", file=self.path / ODOMETRY, field="frame", value=i) from None
            yield self._make_frame(i, odo)
