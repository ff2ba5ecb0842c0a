"""Ground-truth check of an experience map's links: which join places the robot never drove between.

Every experience is stamped with where the robot truly stood when it was made (the
simulator's pose; scoring only, the navigator never sees it). A link records a drive from
one experience to the next, or a recognition of a place, and it claims how far apart its two
ends are (its transition); the straight way between the ends' true places should be free
floor and about that long. A link that cuts through a wall or desk, or whose ends lie much
farther apart or nearer than it claims, was made by a false match (the map put the robot at
an experience it was not at): planning over it sends the robot into the furniture. Doors
count as open (a shut door does not make a link false).
"""

from __future__ import annotations

import numpy as np

WALL_SLACK_M = 0.3    # the way may graze this much obstacle (a corner cut while turning)
CLAIM_SLACK_M = 1.0   # and differ this much from the distance the link claims


def link_truth(obstacles: np.ndarray, origin, resolution: float, made_at: np.ndarray, src: np.ndarray,
               dst: np.ndarray, claimed_m: np.ndarray) -> dict[str, np.ndarray]:
    """Per link: ``length_m`` (straight, between the ends' true places), ``through_m`` (of that
    way inside obstacles of the boolean grid ``obstacles`` with corner ``origin``), ``judged``
    (both ends have a true place) and ``false`` (judged, and through more than WALL_SLACK_M or
    off the link's claimed length ``claimed_m`` by more than CLAIM_SLACK_M). ``made_at``:
    (E, 2) true place per experience, NaN where unknown."""
    src, dst = np.asarray(src, np.int64), np.asarray(dst, np.int64)
    made = np.asarray(made_at, float).reshape(-1, 2)
    n = len(src)
    judged = (src < len(made)) & (dst < len(made))
    a = np.full((n, 2), np.nan)
    b = np.full((n, 2), np.nan)
    a[judged], b[judged] = made[src[judged]], made[dst[judged]]
    judged &= np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    length = np.where(judged, np.hypot(*(b - a).T), np.nan)
    through = np.full(n, np.nan)
    if judged.any():
        step = 0.5 * resolution
        lj = length[judged]
        s = np.arange(0.0, float(lj.max()) + step, step)
        on = s[None, :] <= lj[:, None]
        f = np.clip(s[None, :] / np.maximum(lj[:, None], 1e-9), 0.0, 1.0)
        pts = a[judged, None, :] + f[..., None] * (b - a)[judged, None, :]
        col = np.floor((pts[..., 0] - origin[0]) / resolution).astype(np.int64)
        row = np.floor((pts[..., 1] - origin[1]) / resolution).astype(np.int64)
        h, w = obstacles.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        hit = np.ones(pts.shape[:2], bool)      # off the grid counts as obstacle
        hit[inside] = obstacles[row[inside], col[inside]]
        through[judged] = (hit & on).sum(axis=1) * step
    off = np.abs(np.nan_to_num(length) - np.asarray(claimed_m, float))
    false = judged & ((np.nan_to_num(through) > WALL_SLACK_M) | (off > CLAIM_SLACK_M))
    return {"length_m": length, "through_m": through, "judged": judged, "false": false}


def link_summary(truth: dict[str, np.ndarray], made_time: np.ndarray, tour_end: float | None) -> dict[str, int]:
    """Counts for a run's record: links, judged ones, false ones, and the false ones made
    after the tour (``made_time``: each link's map time; ``tour_end``: the tour's last)."""
    false = truth["false"]
    after = np.zeros_like(false) if tour_end is None else np.asarray(made_time, float) > tour_end
    return {"links": int(len(false)), "judged": int(truth["judged"].sum()), "false": int(false.sum()),
            "false_after_tour": int((false & after).sum())}
