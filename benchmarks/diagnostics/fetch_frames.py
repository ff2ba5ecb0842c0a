"""Fetch diagnostics: every frame the agent grabbed, beside the truth at that moment.

For each grabbed frame (:attr:`tasks.agents.fetch_agent.FetchAgent.on_grab`, a harness hook:
the agent gets nothing back) the scorer notes where the robot truly stood, whether the
instructed object was in the PTZ camera's view then (:meth:`tasks.fetch.FetchTask.in_view`:
inside the frame, nothing hiding it), how far it was and how many pixels tall it stood.
Joined afterwards with the searcher's own log of that frame (RFCH hypotheses for the object,
SIFT's best match count against what it needed), this says where a search that never
recognised lost the object: never in a frame, in frames too small, without a hypothesis, or
short of matches.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

import numpy as np


def frame_truth(task, agent, frame_id: int, instruction: int) -> dict[str, Any]:
    """Ground truth at the grab of ``frame_id``: the robot's true pose, the agent's estimate, the
    head's reading, and for the instructed object: present, in view, camera distance, pixels tall."""
    from sim.sensors import PTZ

    name = task.instruction[0]
    reading, est = agent.frames[frame_id]
    x, y, th = (float(v) for v in task._frame.pose)
    row: dict[str, Any] = {"frame": int(frame_id), "instruction": int(instruction), "object": name,
                           "t": float(agent.clock), "x": x, "y": y, "th": th,
                           "est_x": float(est[0]), "est_y": float(est[1]), "est_th": float(est[2]),
                           "pan": float(reading[0]), "tilt": float(reading[1]), "zoom": float(reading[2]),
                           "present": bool(task.present(name)), "in_view": bool(task.in_view(name)),
                           "distance_m": math.nan, "pixels_tall": 0.0}
    if row["present"]:
        rel, local = task.camera_offset(name)
        m = task.sim.model
        h = float(task._heights.get(name, 0.1))
        depth = -float(local[2])
        row["distance_m"] = float(np.linalg.norm(rel))
        if depth > 0:
            fovy = m.cam_fovy[m.camera(PTZ).id]
            f = (task.sim_config.sensors.ptz.height / 2) / math.tan(math.radians(fovy) / 2)
            row["pixels_tall"] = h * f / depth
    return row


def step_truth(task, agent, instruction: int) -> tuple[float, ...]:
    """(instruction, agent clock, true x, y, heading, estimate x, y, heading) after a step; the
    estimate is in the agent's own frame (its start pose at the origin)."""
    x, y, th = (float(v) for v in task._frame.pose)
    ex, ey, eth = (float(v) for v in agent.searcher.estimate)
    return (float(instruction), float(agent.clock), x, y, th, ex, ey, eth)


def join_search_log(rows: list[dict[str, Any]], searcher_log) -> list[dict[str, Any]]:
    """Each row with the searcher's log of its frame: ``depth`` (0 the 1x view, 1 intermediate,
    2+ far), ``hypotheses`` for the row's object (-1 where no RFCH ran on the frame) and SIFT's
    ``matches`` / ``needed`` (-1 where no verification of that object ran)."""
    hyp = {int(f): (int(depth), counts) for f, depth, counts in searcher_log.hypotheses}
    ver: dict[tuple[int, str], tuple[int, float]] = {}
    for f, n, most, need in searcher_log.verifications:
        ver[(int(f), n)] = (int(most), float(need))
    out = []
    for r in rows:
        depth, counts = hyp.get(r["frame"], (-1, {}))
        matches, needed = ver.get((r["frame"], r["object"]), (-1, -1.0))
        out.append({**r, "depth": depth, "hypotheses": int(counts.get(r["object"], -1)),
                    "matches": matches, "needed": needed})
    return out


def summarise_frames(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per instruction: frames grabbed, how many showed the object, the nearest and largest it
    was in view, and of the frames showing it how many had an RFCH hypothesis for it and how many
    were verified against it (with the most matches any got, and what that frame needed)."""
    by = defaultdict(list)
    for r in rows:
        by[r["instruction"]].append(r)
    out = []
    for k in sorted(by):
        rs = by[k]
        seen = [r for r in rs if r["in_view"]]
        verified = [r for r in seen if r["matches"] >= 0]
        best = max(verified, key=lambda r: r["matches"], default=None)
        out.append({"instruction": k, "object": rs[0]["object"], "frames": len(rs), "in_view": len(seen),
                    "nearest_in_view_m": min((r["distance_m"] for r in seen), default=math.nan),
                    "tallest_in_view_px": max((r["pixels_tall"] for r in seen), default=0.0),
                    "in_view_with_hypothesis": sum(r["hypotheses"] > 0 for r in seen),
                    "in_view_verified": len(verified),
                    "best_matches": best["matches"] if best else -1, "best_needed": best["needed"] if best else -1.0,
                    "best_zoom": best["zoom"] if best else math.nan})
    return out
