"""Procedural textures: deterministic uint8 RGB images from a pattern, two colours and a seed.

Surface textures (walls, floors, furniture) tile seamlessly: their noise is made periodic
by filtering white noise in the Fourier domain. Decoration textures (posters, pictures,
whiteboards, panels, signs, clocks) are drawn from the decoration's seed, so every poster
is different and the same seed always gives the same pixels. ``write_textures`` stores
them as PNG files (written to a temporary name, then renamed).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import cv2
import numpy as np

from ratslam.atomic import write_bytes_atomic
from sim.errors import RenderError
from sim.floorplan import DECORATION_KINDS, TEXTURE_PATTERNS, FloorPlan, Material

DEFAULT_SIZE = 64


def _periodic_noise(rng: np.random.Generator, size: int, cutoff: float) -> np.ndarray:
    """Smooth tileable noise in [0, 1]: white noise low-passed at ``cutoff`` cycles per tile."""
    white = rng.standard_normal((size, size))
    f = np.fft.fftfreq(size) * size
    rad = np.sqrt(f[:, None] ** 2 + f[None, :] ** 2)
    spec = np.fft.fft2(white) * np.exp(-0.5 * (rad / max(cutoff, 1e-3)) ** 2)
    n = np.real(np.fft.ifft2(spec))
    n -= n.min()
    peak = n.max()
    return n / peak if peak > 0 else n


def _mix(c1: np.ndarray, c2: np.ndarray, t: np.ndarray) -> np.ndarray:
    return c1[None, None, :] * (1.0 - t[..., None]) + c2[None, None, :] * t[..., None]


def generate_texture(pattern: str, color: tuple[int, int, int], color2: tuple[int, int, int], seed: int,
                     size: int = DEFAULT_SIZE) -> np.ndarray:
    """A (size, size, 3) uint8 tileable surface texture."""
    if pattern not in TEXTURE_PATTERNS:
        raise RenderError(f"unknown texture pattern; expected one of {', '.join(TEXTURE_PATTERNS)}",
                          field="pattern", value=pattern)
    if size < 8 or size & (size - 1):
        raise RenderError("texture size must be a power of two >= 8", field="size", value=size)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, TEXTURE_PATTERNS.index(pattern)])
    c1 = np.asarray(color, float)
    c2 = np.asarray(color2, float)
    yy, xx = np.mgrid[0:size, 0:size] / size  # [0, 1) tile coordinates
    if pattern == "plain":
        img = _mix(c1, c2, 0.15 * _periodic_noise(rng, size, 3.0))
    elif pattern == "noise":
        img = _mix(c1, c2, _periodic_noise(rng, size, 4.0))
    elif pattern == "carpet":
        t = 0.6 * _periodic_noise(rng, size, size / 4) + 0.4 * _periodic_noise(rng, size, 3.0)
        img = _mix(c1, c2, t)
    elif pattern == "concrete":
        t = 0.7 * _periodic_noise(rng, size, 6.0) + 0.3 * (rng.random((size, size)) > 0.97)
        img = _mix(c1, c2, np.clip(t, 0, 1))
    elif pattern == "stripes":
        t = (np.floor(xx * 8) % 2).astype(float)
        img = _mix(c1, c2, t) + 8.0 * (_periodic_noise(rng, size, 4.0)[..., None] - 0.5)
    elif pattern == "checker":
        t = ((np.floor(xx * 2) + np.floor(yy * 2)) % 2).astype(float)
        img = _mix(c1, c2, t) + 6.0 * (_periodic_noise(rng, size, 4.0)[..., None] - 0.5)
    elif pattern == "tiles":
        n = 4
        gx = (xx * n) % 1.0
        gy = (yy * n) % 1.0
        grout = (gx < 0.06) | (gy < 0.06)
        shade = rng.uniform(-0.08, 0.08, (n, n))
        tile_shade = shade[(yy * n).astype(int) % n, (xx * n).astype(int) % n]
        img = c1[None, None, :] * (1.0 + tile_shade[..., None])
        img[grout] = c2
    elif pattern == "bricks":
        rows = 8
        r = np.floor(yy * rows)
        offset = (r % 2) * 0.25
        bx = (xx + offset) * 4 % 1.0
        by = (yy * rows) % 1.0
        mortar = (bx < 0.05) | (by < 0.1)
        ids = (r * 4 + np.floor((xx + offset) * 4) % 4).astype(int)
        shade = rng.uniform(-0.12, 0.12, rows * 4)
        img = c1[None, None, :] * (1.0 + shade[ids % (rows * 4)][..., None])
        img[mortar] = c2
    else:  # wood: horizontal grain, waves bent by noise
        warp = _periodic_noise(rng, size, 2.0)
        t = 0.5 + 0.5 * np.sin(2 * np.pi * (yy * 6 + 1.5 * warp))
        img = _mix(c1, c2, t ** 3)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def material_texture(material: Material, size: int = DEFAULT_SIZE) -> np.ndarray:
    """The texture of a floor-plan material."""
    return generate_texture(material.pattern, material.color, material.color2, material.seed, size)


_PALETTE = np.array([
    (220, 60, 50), (40, 110, 200), (250, 200, 40), (40, 160, 90), (150, 70, 170), (240, 130, 40),
    (30, 30, 40), (240, 240, 235), (60, 190, 200), (200, 60, 130),
], dtype=np.uint8)


def decoration_texture(kind: str, seed: int, size: int = DEFAULT_SIZE) -> np.ndarray:
    """A (size, size, 3) picture for a wall decoration; every seed looks different."""
    if kind not in DECORATION_KINDS:
        raise RenderError(f"unknown decoration kind; expected one of {', '.join(DECORATION_KINDS)}",
                          field="kind", value=kind)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 7 + DECORATION_KINDS.index(kind)])
    s = size
    col = lambda: tuple(int(v) for v in _PALETTE[rng.integers(len(_PALETTE))])  # noqa: E731
    if kind == "whiteboard":
        img = np.full((s, s, 3), 245, np.uint8)
        for _ in range(int(rng.integers(3, 7))):
            pts = (rng.random((int(rng.integers(3, 7)), 2)) * s).astype(np.int32)
            cv2.polylines(img, [pts], False, col(), 1, cv2.LINE_8)
        cv2.rectangle(img, (0, 0), (s - 1, s - 1), (150, 150, 155), max(1, s // 32))
        return img
    if kind == "panel":
        img = np.zeros((s, s, 3), np.uint8)
        img[:] = col()
        return img
    if kind == "clock":
        img = np.full((s, s, 3), 235, np.uint8)
        c = (s // 2, s // 2)
        cv2.circle(img, c, s // 2 - 2, (30, 30, 30), max(1, s // 16))
        for a in rng.uniform(0, 2 * np.pi, 2):
            r = rng.uniform(0.25, 0.4) * s
            cv2.line(img, c, (int(c[0] + r * np.sin(a)), int(c[1] - r * np.cos(a))), (20, 20, 20), max(1, s // 24))
        return img
    if kind == "sign":
        img = np.zeros((s, s, 3), np.uint8)
        img[:] = col()
        ink = (255, 255, 255) if img[0, 0].mean() < 128 else (20, 20, 20)
        for k in range(int(rng.integers(2, 5))):
            y = int(s * (0.2 + 0.6 * rng.random()))
            x0 = int(s * 0.1)
            x1 = int(s * rng.uniform(0.4, 0.9))
            cv2.rectangle(img, (x0, y), (x1, y + max(1, s // 12)), ink, -1)
        return img
    if kind == "picture":
        top, bottom = np.array(col(), float), np.array(col(), float)
        t = np.linspace(0, 1, s)[:, None, None]
        img = (top * (1 - t) + bottom * t).repeat(s, axis=1)
        img = np.clip(img, 0, 255).astype(np.uint8)
        horizon = int(s * rng.uniform(0.4, 0.7))
        ridge = (horizon + (rng.standard_normal(8).cumsum() * s / 20)).astype(int)
        xs = np.linspace(0, s - 1, 8).astype(np.int32)
        poly = np.vstack([np.column_stack([xs, np.clip(ridge, 0, s - 1)]), [[s - 1, s - 1], [0, s - 1]]]).astype(np.int32)
        cv2.fillPoly(img, [poly], col())
        cv2.circle(img, (int(rng.uniform(0.2, 0.8) * s), int(rng.uniform(0.1, 0.3) * s)), max(2, s // 10), col(), -1)
        cv2.rectangle(img, (0, 0), (s - 1, s - 1), (60, 40, 20), max(1, s // 16))
        return img
    # poster: a bold background, a few big shapes, lines of "text"
    img = np.zeros((s, s, 3), np.uint8)
    img[:] = col()
    for _ in range(int(rng.integers(2, 5))):
        shape = int(rng.integers(3))
        c = col()
        if shape == 0:
            p0 = (rng.random(2) * s).astype(int)
            p1 = (rng.random(2) * s).astype(int)
            cv2.rectangle(img, tuple(int(v) for v in p0), tuple(int(v) for v in p1), c, -1)
        elif shape == 1:
            cv2.circle(img, tuple(int(v) for v in (rng.random(2) * s)), int(rng.uniform(0.1, 0.3) * s), c, -1)
        else:
            pts = (rng.random((3, 2)) * s).astype(np.int32)
            cv2.fillPoly(img, [pts], c)
    ink = col()
    for k in range(int(rng.integers(1, 4))):
        y = int(s * (0.75 + 0.07 * k))
        cv2.rectangle(img, (int(s * 0.1), y), (int(s * rng.uniform(0.5, 0.9)), y + max(1, s // 24)), ink, -1)
    return img


def texture_for_key(plan: FloorPlan, key: str, size: int = DEFAULT_SIZE) -> np.ndarray:
    """The texture a plan uses under ``key``: a material name or a decoration's
    ``texture_key`` ("<kind>_<seed>")."""
    known = {m.name: m for m in plan.materials}
    if key in known:
        return material_texture(known[key], size)
    kind, sep, seed = key.rpartition("_")
    if sep and kind in DECORATION_KINDS and seed.lstrip("-").isdigit():
        return decoration_texture(kind, int(seed), size)
    raise RenderError("no material or decoration texture of that name", file=plan.file, field="texture",
                      value=key)


def plan_texture_keys(plan: FloorPlan) -> list[str]:
    """Every texture key a plan uses: its materials, then its decorations' textures."""
    keys = [m.name for m in plan.materials]
    for w in plan.walls:
        for d in w.decorations:
            if d.texture_key not in keys:
                keys.append(d.texture_key)
    return keys


def write_png(image: np.ndarray, path: str | os.PathLike) -> Path:
    """Write an RGB uint8 image as PNG atomically."""
    path = Path(path)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR))
    if not ok:
        raise RenderError("PNG encoding failed", file=path)
    return write_bytes_atomic(path, buf.tobytes())


def write_textures(plan: FloorPlan, directory: str | os.PathLike, size: int = DEFAULT_SIZE,
                   keys: list[str] | None = None) -> Mapping[str, Path]:
    """Write each texture of the plan as ``<directory>/<key>.png``; returns key -> path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    out = {}
    for key in keys if keys is not None else plan_texture_keys(plan):
        out[key] = write_png(texture_for_key(plan, key, size), directory / f"{key}.png")
    return out


def asphalt_texture(seed: int, shade: float, size: int = 128) -> np.ndarray:
    """A (size, size, 3) uint8 tileable road surface: grey ``shade`` (0-1) with blotches of
    wear and repair a few per tile, finer grain and speckle. Scanline visual odometry reads
    the road's flow from this texture (a plain road has nothing that moves)."""
    if size < 8 or size & (size - 1):
        raise RenderError("texture size must be a power of two >= 8", field="size", value=size)
    if not (isinstance(shade, (int, float)) and 0.0 <= shade <= 1.0):
        raise RenderError("must be a grey level in [0, 1]", field="shade", value=shade)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 101])
    t = (0.55 * _periodic_noise(rng, size, 3.0) + 0.3 * _periodic_noise(rng, size, 9.0)
         + 0.15 * rng.random((size, size)))
    t = (t - t.mean()) / max(float(t.std()), 1e-9)
    grey = 255.0 * shade * (1.0 + 0.22 * np.clip(t, -2.5, 2.5))
    return np.repeat(np.clip(np.rint(grey), 0, 255).astype(np.uint8)[..., None], 3, axis=2)


__all__ = ["DEFAULT_SIZE", "generate_texture", "material_texture", "decoration_texture", "asphalt_texture", "texture_for_key",
           "plan_texture_keys", "write_png", "write_textures"]
