"""Atomic file writes for the harness: a temporary name in the same folder, then a rename.

A run killed at any moment therefore never leaves a half-written ``results.json``,
episode record or plot that looks finished.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ratslam.atomic import write_bytes_atomic, write_text_atomic

__all__ = ["write_bytes_atomic", "write_text_atomic", "dumps_json", "write_json_atomic", "save_figure_atomic"]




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
