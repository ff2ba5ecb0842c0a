"""The harness's files: atomic writes (a temporary name in the same folder, then a rename), the run folder's layout.

A run killed at any moment therefore never leaves a half-written ``results.json``,
episode record or plot that looks finished.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ratslam.atomic import write_bytes_atomic, write_text_atomic

__all__ = ["write_bytes_atomic", "write_text_atomic", "dumps_json", "write_json_atomic", "save_figure_atomic",
           "read_json_document", "check_output_file", "episode_dir"]




def dumps_json(data: Any) -> str:
    """Canonical JSON text: sorted keys, two-space indent, trailing newline (stable bytes)."""
    return json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_json_atomic(path: str | os.PathLike, data: Any) -> Path:
    """Atomically write ``data`` as canonical JSON."""
    return write_text_atomic(path, dumps_json(data))


def save_figure_atomic(figure: Any, path: str | os.PathLike, dpi: int = 110) -> Path:
    """Render a matplotlib figure to PNG bytes and write them atomically."""
    import io

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    return write_bytes_atomic(path, buffer.getvalue())


def read_json_document(path: Path, fmt: str, what: str) -> dict[str, Any]:
    """A JSON object whose ``format`` is ``fmt`` (``what`` names the kind of file in the errors:
    "results file", "sweep index"); a UsageError naming the file when missing or malformed."""
    from benchmarks.harness.errors import UsageError

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{what} not found", file=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UsageError(f"not valid JSON: {exc}", file=path) from None
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise UsageError(f"not a ratsim {what} (expected format {fmt!r})", file=path, field="format",
                         value=data.get("format") if isinstance(data, dict) else None)
    return data


def check_output_file(text: str, suffix: str, what: str, option: str = "--out") -> Path:
    """The path a command will write (a ``suffix`` file, ``what`` in the errors: "a .png file",
    in a folder that exists), checked before any work; a UsageError naming ``option`` otherwise."""
    from benchmarks.harness.errors import UsageError

    out = Path(text)
    if out.suffix.lower() != suffix:
        raise UsageError(f"must name {what}", field=option, value=text)
    if out.is_dir():
        raise UsageError(f"is a folder: name the {suffix} file to write", field=option, value=text)
    if not out.parent.is_dir():
        raise UsageError("its folder does not exist", field=option, value=text)
    return out


def episode_dir(out_dir: str | Path, seed: int) -> Path:
    """Where a run keeps one seed's episode: ``OUT/episodes/seed-0007``."""
    return Path(out_dir) / "episodes" / f"seed-{seed:04d}"
