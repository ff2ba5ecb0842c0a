"""Saving and loading the whole RatSLAM state: one ``.npz`` file with a JSON header.

The header (format name, version, the full configuration, counters) is stored as a string
array in the archive; every other entry is an array of one component's state. Files are
written to a temporary name in the same folder and renamed, so a crash never leaves a
half-written map. Resuming from a saved state gives exactly the outputs an uninterrupted run
would have given. A corrupt, truncated or incompatible file raises :class:`StateFileError`.
"""

from __future__ import annotations

import json
import os
import tokenize
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ratslam.atomic import atomic_open
from ratslam.config import config_from_dict
from ratslam.errors import ConfigError, StateFileError
from ratslam.system import RatSLAM

FORMAT = "ratslam-state"
VERSION = 1
_HEADER = "__header__"
_KINDS = "__kinds__"


def _encode(value: object) -> tuple[np.ndarray, str]:
    """A state value as an array plus how to restore its Python type."""
    if isinstance(value, np.ndarray):
        return value, "array"
    if isinstance(value, (bool, np.bool_)):
        return np.array(bool(value)), "bool"
    if isinstance(value, (int, np.integer)):
        return np.array(int(value), dtype=np.int64), "int"
    if isinstance(value, (float, np.floating)):
        return np.array(float(value)), "float"
    if isinstance(value, str):
        return np.array(value), "str"
    if isinstance(value, np.generic):
        return np.asarray(value), "array"
    raise TypeError(f"cannot store a {type(value).__name__} in a state file")


def _decode(array: np.ndarray, kind: str) -> object:
    if kind == "array":
        return array
    if kind == "bool":
        return bool(array)
    if kind == "int":
        return int(array)
    if kind == "float":
        return float(array)
    if kind == "str":
        return str(array)
    raise StateFileError("unknown value kind", field=_KINDS, value=kind)


def save_state(system: RatSLAM, path: str | os.PathLike) -> Path:
    """Write ``system``'s whole state to ``path`` (atomically); returns the path."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    kinds: dict[str, str] = {}
    for key, value in system.state_dict().items():
        arrays[key], kinds[key] = _encode(value)
    header = {"format": FORMAT, "version": VERSION, "config": system.config.to_dict(),
              "counters": system.counters()}
    arrays[_HEADER] = np.array(json.dumps(header, sort_keys=True))
    arrays[_KINDS] = np.array(json.dumps(kinds, sort_keys=True))
    with atomic_open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return path


def read_header(path: str | os.PathLike) -> dict:
    """The JSON header of a state file (format, version, config, counters)."""
    with _open(Path(path)) as data:
        return _header(data, Path(path))


#: what numpy and zipfile raise on a damaged .npz (a flipped byte in a member's header can
#: claim a zip version or compression zipfile does not implement: NotImplementedError; in an
#: array's .npy header, numpy's parse of it: SyntaxError or tokenize.TokenError)
_DAMAGED = (OSError, ValueError, zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, SyntaxError,
            tokenize.TokenError)


def _open(path: Path):
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise StateFileError("no such file", file=str(path)) from None
    except _DAMAGED as exc:
        raise StateFileError(f"not a RatSLAM state file ({exc})", file=str(path)) from None


def _header(data, path: Path) -> dict:
    if _HEADER not in data.files:
        raise StateFileError("not a RatSLAM state file (no header)", file=str(path), field=_HEADER)
    try:
        header = json.loads(str(data[_HEADER]))
    except _DAMAGED as exc:
        raise StateFileError(f"unreadable header ({exc})", file=str(path), field=_HEADER) from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise StateFileError(f"not a RatSLAM state file (format is not {FORMAT!r})", file=str(path),
                             field="format", value=header.get("format") if isinstance(header, dict) else header)
    if header.get("version") != VERSION:
        raise StateFileError(f"incompatible version (this code reads version {VERSION})", file=str(path),
                             field="version", value=header.get("version"))
    return header


def load_state(path: str | os.PathLike) -> RatSLAM:
    """A :class:`RatSLAM` in exactly the state that was saved to ``path``."""
    path = Path(path)
    with _open(path) as data:
        header = _header(data, path)
        try:
            config = config_from_dict(header.get("config", {}), file=str(path))
        except ConfigError as exc:
            raise StateFileError(f"incompatible configuration: {exc.message}", file=str(path),
                                 field=f"config.{exc.field}" if exc.field else "config",
                                 value=exc.value if exc.has_value else None) from None
        try:
            kinds = json.loads(str(data[_KINDS]))
            state = {k: _decode(data[k], kinds[k]) for k in data.files if k not in (_HEADER, _KINDS)}
        except StateFileError:
            raise
        except KeyError as exc:
            raise StateFileError("entry missing from the state file", file=str(path), field=str(exc)) from None
        except _DAMAGED as exc:
            raise StateFileError(f"corrupt state file ({exc})", file=str(path)) from None
    system = RatSLAM(config)
    try:
        system.load_state_dict(state)
    except StateFileError as exc:
        raise StateFileError(exc.message, file=str(path), field=exc.field,
                             value=exc.value if exc.has_value else None) from None
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        raise StateFileError(f"inconsistent state ({exc})", file=str(path)) from None
    return system
