"""Experience-map maintenance for lifelong operation: pruning to a maximum density.

After Milford and Wyeth, "Persistent navigation and mapping using a biologically inspired SLAM
system" (IJRR 2010): the map keeps at most one experience per ``radius`` metres of map
distance. Experiences closer than that to an older survivor are merged into it, and their links
are re-attached to the survivors, so every path through the pruned experiences still exists
(its travel time kept, up to the time spent between a pruned experience and its survivor).
These are pure functions over the map's arrays; :meth:`ExperienceMap.prune` applies them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ratslam.errors import InputError


@dataclass(frozen=True)
class PruneResult:
    """What a prune did: ``survivor[i]`` is the new id of old experience ``i`` (its survivor's
    id when it was merged), so callers can remap the experience ids they hold."""

    survivor: np.ndarray              # (N_old,) new id of each old experience
    kept: np.ndarray                  # old ids of the surviving experiences (new id = position)
    removed: int                      # experiences merged away
    links_before: int                 # active links before
    links_after: int                  # links after (re-attached, duplicates collapsed)
    retired_templates: np.ndarray     # templates that no surviving experience refers to


def density_survivors(xy: np.ndarray, radius: float, keep: int = 0) -> np.ndarray:
    """For map positions ``xy`` (N, 2): the index of the experience each one merges into
    (itself for a survivor). Greedy, oldest first: an experience survives unless it lies
    within ``radius`` of an older survivor, so survivors are pairwise at least ``radius``
    apart. The first ``keep`` (frozen) experiences all survive."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if not (np.isfinite(radius) and radius > 0):
        raise InputError("must be a finite number > 0", field="radius", value=radius)
    n = xy.shape[0]
    owner = np.full(n, -1, dtype=np.int64)
    owner[:keep] = np.arange(min(keep, n))
    if n == 0:
        return owner
    tree = cKDTree(xy)
    # strictly inside the radius: a survivor exactly `radius` away is kept
    near = tree.query_ball_point(xy, np.nextafter(radius, 0.0))
    for i in range(n):
        if owner[i] >= 0 and owner[i] != i:
            continue
        owner[i] = i
        nb = np.asarray(near[i], dtype=np.int64)
        nb = nb[(owner[nb] < 0)]
        owner[nb] = i
    return owner


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a (+) b for rows of planar poses (x, y, theta)."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack([a[:, 0] + c * b[:, 0] - s * b[:, 1], a[:, 1] + s * b[:, 0] + c * b[:, 1],
                            a[:, 2] + b[:, 2]])


def _between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """inverse(a) (+) b: pose b in pose a's frame, for rows."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, b[:, 2] - a[:, 2]])


def merge_links(poses: np.ndarray, owner: np.ndarray, links: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Re-attach links to survivors. ``links``: column arrays (src, dst, d, heading, facing, dt,
    behaviour, confidence, time) of the active links; ``owner``: :func:`density_survivors`.

    A link a->b becomes owner[a]->owner[b] with the transition (owner[a] to a, from the map
    poses) (+) (the link's own measured transition) (+) (b to owner[b]), and its time grows by
    the time between each end and its survivor (a direct link's time where there is one, else
    the distance at the map's median link speed). A link inside one survivor's group goes.
    Several links joining one pair collapse into one: a link that joined two survivors
    already is kept as it was (no such link is lost), at the cheapest time of the group.
    Returns (the new columns, ids in old numbering), and the kept links' source indices."""
    src, dst = links["src"], links["dst"]
    a, b = owner[src], owner[dst]
    moved_a, moved_b = a != src, b != dst
    out = {k: np.array(v, copy=True) for k, v in links.items()}
    out["src"], out["dst"] = a, b
    speed = links["d"] / np.where(links["dt"] > 0, links["dt"], np.nan)
    speed = speed[np.isfinite(speed) & (speed > 0)]
    v_med = float(np.median(speed)) if speed.size else 0.3
    # the time from each experience to its survivor: a direct link's (the cheapest), else distance / speed
    direct = {}
    for k in np.flatnonzero((owner[src] == dst) | (owner[dst] == src)):
        key = (int(src[k]), int(dst[k])) if owner[src[k]] == dst[k] else (int(dst[k]), int(src[k]))
        direct[key] = min(direct.get(key, np.inf), float(links["dt"][k]))

    def to_owner(ids: np.ndarray) -> np.ndarray:
        dist = np.hypot(*(poses[ids, :2] - poses[owner[ids], :2]).T)
        t = dist / v_med
        for j, i in enumerate(ids.tolist()):
            t[j] = direct.get((i, int(owner[i])), t[j])
        return t

    moved = moved_a | moved_b
    if moved.any():
        k = np.flatnonzero(moved)
        trans = np.column_stack([links["d"][k] * np.cos(links["heading"][k]),
                                 links["d"][k] * np.sin(links["heading"][k]), links["facing"][k]])
        pre = _between(poses[a[k]], poses[src[k]])          # the pruned source in its survivor's frame
        post = _between(poses[dst[k]], poses[b[k]])         # the survivor of the destination, from it
        t = _compose(_compose(pre, trans), post)
        out["d"][k] = np.hypot(t[:, 0], t[:, 1])
        out["heading"][k] = np.where(out["d"][k] > 0, np.arctan2(t[:, 1], t[:, 0]), 0.0)
        out["facing"][k] = (t[:, 2] + np.pi) % (2.0 * np.pi) - np.pi
        extra = np.zeros(k.size)
        ka, kb = moved_a[k], moved_b[k]
        extra[ka] += to_owner(src[k][ka])
        extra[kb] += to_owner(dst[k][kb])
        out["dt"][k] = links["dt"][k] + extra
    keep = a != b
    # one link per unordered pair: an original survivor-survivor link first, then the cheapest
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n = int(owner.size)
    pair = lo * n + hi
    order = np.lexsort((out["dt"], moved, pair))
    order = order[keep[order]]
    pair_sorted = pair[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = pair_sorted[1:] != pair_sorted[:-1]
    chosen = order[first]
    if chosen.size:
        cheapest = np.minimum.reduceat(out["dt"][order], np.flatnonzero(first))
        out["dt"][chosen] = cheapest
    chosen = np.sort(chosen)
    return {k: v[chosen] for k, v in out.items()}, chosen
