"""Heading from the building's walls: offices are built at right angles (a Manhattan world).

A laser scan of an office shows long straight walls, desk fronts and partitions that run along
one of two perpendicular axes. Their direction in the robot's frame, taken modulo 90 degrees,
tells the robot's heading against those axes up to a quarter turn; the axes themselves are
learnt from the first scans, while the heading the robot was started with is still right. Wheel
odometry's heading drifts with every metre and every turn; held to the walls it does not. This
is an assumption about buildings (it fails in a round or a slanted one, where the scans' walls
do not agree and nothing is corrected), not ground truth: the robot measures everything itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tasks.errors import TaskError, check_config_fields


@dataclass(frozen=True)
class WallHeadingConfig:
    """How walls are measured in a scan and how far they move the heading."""

    window_hits: int = 10            # a wall's direction from a line fitted to this many consecutive laser hits ...
    max_gap_m: float = 0.12          # ... none of them farther than this from the next ...
    flat_m: float = 0.02             # ... lying this near the line (rms; the laser's noise is 0.01 m). Per scan in a
                                     # test room with that noise: 0.24 degrees (sd) against 0.42 from 6 hits
    min_strength: float = 0.5        # a scan is a reference when its lines agree this well modulo 90 degrees
                                     # (the weighted mean of exp(4i angle): 1 when every line lies on the axes) ...
    min_wall_m: float = 2.0          # ... over this much wall in all
    frame_scans: int = 20            # the axes: the length-weighted mean of the first this many references' directions
                                     # (one scan errs 0.24 degrees (sd); an earlier form's first scan was 0.56 degrees off
                                     # on multiroom seed 1) ...
    frame_turn_deg: float = 5.0      # ... taken while the heading is within this of the first one's: a turn's wheel slip
                                     # (the fetch env's tour turned 9 degrees wrong at the charger before its 20th
                                     # reference) would go into the axes
    gain: float = 0.2                # after that each reference moves the heading this fraction of the way to the axes ...
    max_correction_deg: float = 4.0  # ... unless it disagrees more than this (clutter, a slanted wall)

    def __post_init__(self) -> None:
        check_config_fields(self, "wall_heading", positive=("max_gap_m", "flat_m", "min_wall_m", "max_correction_deg",
                                                            "frame_turn_deg"),
                            fractions=("min_strength", "gain"), at_least_one=("frame_scans",))
        if not isinstance(self.window_hits, int) or self.window_hits < 3:
            raise TaskError("must be an integer >= 3", field="wall_heading.window_hits", value=self.window_hits)


def wall_direction(points: np.ndarray, config: WallHeadingConfig | None = None) -> tuple[float, float, float]:
    """(direction of the walls modulo 90 degrees in the points' frame (rad, in [-pi/4, pi/4]),
    strength in [0, 1], metres of wall measured) from laser hits ``points`` (N, 2) in beam order:
    a line fitted (principal axis) to every run of ``window_hits`` consecutive hits along a
    straight surface, their directions averaged as exp(4i angle) weighted by the fit's
    information (the spread along the line). (0, 0, 0) with too little wall."""
    c = config or WallHeadingConfig()
    k = c.window_hits
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    if len(pts) < k:
        return 0.0, 0.0, 0.0
    short = np.hypot(*np.diff(pts, axis=0).T) < c.max_gap_m
    runs = np.concatenate([[0], np.cumsum(short)])
    start = np.flatnonzero(runs[k - 1:] - runs[:len(runs) - k + 1] == k - 1)  # windows whose gaps are all short
    if len(start) == 0:
        return 0.0, 0.0, 0.0
    win = pts[start[:, None] + np.arange(k)[None, :]]
    d = win - win.mean(axis=1, keepdims=True)
    sxx, syy, sxy = (d[..., 0] ** 2).sum(axis=1), (d[..., 1] ** 2).sum(axis=1), (d[..., 0] * d[..., 1]).sum(axis=1)
    half = np.sqrt((sxx - syy) ** 2 / 4 + sxy ** 2)
    along, across = (sxx + syy) / 2 + half, (sxx + syy) / 2 - half
    flat = np.sqrt(np.maximum(across, 0.0) / k) < c.flat_m
    if not flat.any():
        return 0.0, 0.0, 0.0
    z = (along[flat] * np.exp(2j * np.arctan2(2 * sxy[flat], sxx[flat] - syy[flat]))).sum()  # exp(4i angle)
    metres = float(np.sqrt(12 * along[flat] / k).sum() / k)  # a window's length, each hit's share of it
    return float(np.angle(z) / 4), float(abs(z) / along[flat].sum()), metres


class WallHeading:
    """Learns the building's axes from the first reference scans (while the heading is still
    near the first one's), then pulls the heading to them."""

    def __init__(self, config: WallHeadingConfig | None = None) -> None:
        self.config = config or WallHeadingConfig()
        self.axes: float | None = None  # the axes' direction modulo 90 degrees in the map frame (rad)
        self._sum = 0j
        self._seen = 0
        self._first: float | None = None  # the heading at the first reference
        self._learning = True
        self.corrections = 0            # headings moved

    def correct(self, heading: float, points: np.ndarray) -> float:
        """The heading after the scan ``points`` (robot frame, beam order) taken at ``heading``."""
        c = self.config
        direction, strength, metres = wall_direction(points, c)
        if strength < c.min_strength or metres < c.min_wall_m:
            return heading
        world = heading + direction
        if self._first is None:
            self._first = heading
        if self._learning and self._seen < c.frame_scans \
                and abs(math.remainder(heading - self._first, 2 * math.pi)) <= math.radians(c.frame_turn_deg):
            self._sum += metres * np.exp(4j * world)
            self._seen += 1
            self.axes = float(np.angle(self._sum) / 4)
            return heading
        self._learning = False  # the axes are fixed from here on
        error = math.remainder(self.axes - world, math.pi / 2)
        if abs(error) > math.radians(c.max_correction_deg):
            return heading
        self.corrections += 1
        return heading + c.gain * error
