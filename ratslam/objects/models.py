"""A taught object: both views, their masks, the RFCH codebook and histogram, SIFT features.

Saved as one ``.npz`` (written to a temporary name, then renamed); loading checks every
field and raises :class:`StateFileError` naming the file and field on anything corrupt.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ratslam.atomic import atomic_open
from ratslam.errors import StateFileError
from ratslam.objects.rfch import Codebook

FORMAT_VERSION = 1


@dataclass(frozen=True)
class ObjectModel:
    """Everything recognition needs about one object.

    ``rfch_*``: the small-scale view used for hypotheses, ``sift_*``: the close-up view used
    for verification (images RGB uint8, masks bool). ``window_px`` is the (h, w) bounding box
    of the RFCH mask, the search-window size. ``sift_keypoints`` are (x, y) in the close-up.
    """

    name: str
    size_class: str
    rfch_threshold: float
    rfch_image: np.ndarray
    rfch_mask: np.ndarray
    sift_image: np.ndarray
    sift_mask: np.ndarray
    codebook: Codebook
    histogram: np.ndarray
    window_px: tuple[int, int]
    d_max: float
    sift_keypoints: np.ndarray
    sift_descriptors: np.ndarray
    sift_fraction: float = 1.0 / 20.0
    sift_reference_range_m: float = float("nan")  # range at 1x that looks like the close-up
    surface: str = "plane"  # "plane" | "cylinder": which verification model its label follows

    @property
    def n_training_features(self) -> int:
        return int(self.sift_descriptors.shape[0])

    @property
    def sift_threshold(self) -> float:
        """Matches needed to recognise: the paper's 1/20 of the training features."""
        return self.sift_fraction * self.n_training_features


_ARRAYS = {
    "rfch_image": (np.uint8, 3),
    "rfch_mask": (np.bool_, 2),
    "sift_image": (np.uint8, 3),
    "sift_mask": (np.bool_, 2),
    "centers": (np.float32, 2),
    "mean": (np.float32, 1),
    "scale": (np.float32, 1),
    "reject_radius": (np.float32, 1),
    "histogram": (np.float64, 2),
    "sift_keypoints": (np.float32, 2),
    "sift_descriptors": (np.float32, 2),
}
_SCALARS = ("version", "name", "size_class", "rfch_threshold", "window_px", "d_max", "sift_fraction", "sift_reference_range_m")


def save_model(model: ObjectModel, path: str | os.PathLike) -> Path:
    """Write ``model`` to ``path`` (.npz) atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "version": np.int64(FORMAT_VERSION),
        "name": np.str_(model.name),
        "size_class": np.str_(model.size_class),
        "rfch_threshold": np.float64(model.rfch_threshold),
        "reject_radius": np.asarray(model.codebook.reject_radius, np.float32),
        "window_px": np.asarray(model.window_px, dtype=np.int64),
        "d_max": np.float64(model.d_max),
        "sift_fraction": np.float64(model.sift_fraction),
        "sift_reference_range_m": np.float64(model.sift_reference_range_m),
        "surface": np.str_(model.surface),
        "rfch_image": model.rfch_image,
        "rfch_mask": model.rfch_mask,
        "sift_image": model.sift_image,
        "sift_mask": model.sift_mask,
        "centers": model.codebook.centers,
        "mean": model.codebook.mean,
        "scale": model.codebook.scale,
        "histogram": model.histogram,
        "sift_keypoints": model.sift_keypoints,
        "sift_descriptors": model.sift_descriptors,
    }
    with atomic_open(path, "wb") as handle:
        np.savez_compressed(handle, **payload)
    return path


def load_model(path: str | os.PathLike) -> ObjectModel:
    """Read a model written by :func:`save_model`; ``StateFileError`` if corrupt."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            fields = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise StateFileError("no such file", file=path) from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise StateFileError(f"not a readable object model ({exc.__class__.__name__}: {exc})", file=path) from None
    for key in _SCALARS + tuple(_ARRAYS):
        if key not in fields:
            raise StateFileError("missing field", file=path, field=key)
    if int(fields["version"]) != FORMAT_VERSION:
        raise StateFileError(f"unsupported version (expected {FORMAT_VERSION})", file=path, field="version", value=int(fields["version"]))
    for key, (dtype, ndim) in _ARRAYS.items():
        arr = fields[key]
        if arr.dtype != dtype or arr.ndim != ndim:
            raise StateFileError(f"expected {np.dtype(dtype).name} with {ndim} dims", file=path, field=key, value=(str(arr.dtype), arr.shape))
    k, d = fields["centers"].shape
    checks = {
        "mean": fields["mean"].shape == (d,),
        "reject_radius": fields["reject_radius"].shape == (k,),
        "scale": fields["scale"].shape == (d,) and bool(np.all(fields["scale"] > 0)),
        "histogram": fields["histogram"].shape == (k, k) and bool(np.all(np.isfinite(fields["histogram"]))),
        "rfch_mask": fields["rfch_mask"].shape == fields["rfch_image"].shape[:2],
        "sift_mask": fields["sift_mask"].shape == fields["sift_image"].shape[:2],
        "sift_keypoints": fields["sift_keypoints"].shape == (fields["sift_descriptors"].shape[0], 2),
        "window_px": fields["window_px"].shape == (2,) and bool(np.all(fields["window_px"] > 0)),
        "size_class": str(fields["size_class"]) in ("small", "large"),
        "surface": str(fields.get("surface", "plane")) in ("plane", "cylinder"),
    }
    for key, ok in checks.items():
        if not ok:
            raise StateFileError("inconsistent with the other fields", file=path, field=key, value=getattr(fields.get(key), "shape", None))
    codebook = Codebook(
        centers=fields["centers"],
        mean=fields["mean"],
        scale=fields["scale"],
        reject_radius=fields["reject_radius"],
    )
    return ObjectModel(
        name=str(fields["name"]),
        size_class=str(fields["size_class"]),
        rfch_threshold=float(fields["rfch_threshold"]),
        rfch_image=fields["rfch_image"],
        rfch_mask=fields["rfch_mask"],
        sift_image=fields["sift_image"],
        sift_mask=fields["sift_mask"],
        codebook=codebook,
        histogram=fields["histogram"],
        window_px=(int(fields["window_px"][0]), int(fields["window_px"][1])),
        d_max=float(fields["d_max"]),
        sift_keypoints=fields["sift_keypoints"],
        sift_descriptors=fields["sift_descriptors"],
        sift_fraction=float(fields["sift_fraction"]),
        sift_reference_range_m=float(fields["sift_reference_range_m"]),
        surface=str(fields["surface"]) if "surface" in fields else "plane",  # older files: planar
    )
