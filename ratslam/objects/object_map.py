"""Recognitions put in the robot's map (paper 004, IV): each stored at the navigation-graph
node it was made from, with the camera pose from the robot's own estimate and the bearing;
an object seen from two or more nodes is placed by triangulating one ray per node.

Everything is in the frame of the poses it is given (the robot's map); ground truth never
enters here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ratslam.errors import InputError
from ratslam.objects.triangulate import BearingObservation, Triangulation, triangulate


@dataclass(frozen=True)
class Recognition:
    """One recognition: object, node, camera pose (x, y, heading of the camera) in the map
    frame, world bearing to the object (rad), time (s), SIFT matches, zoom, and the id of the
    frame it came from (lets a scorer look up what the camera really saw), and the range the
    match's scale gives (nan where it gives none)."""

    name: str
    node: int
    camera_x: float
    camera_y: float
    camera_heading: float
    bearing: float
    t: float
    matches: int = 0
    zoom: float = 1.0
    frame_id: int = -1
    range_m: float = math.nan


class ObjectMap:
    """Recognitions by node; objects placed from the nodes that saw them."""

    def __init__(self) -> None:
        self.recognitions: list[Recognition] = []

    def add(self, r: Recognition) -> None:
        if not all(math.isfinite(v) for v in (r.camera_x, r.camera_y, r.bearing)):
            raise InputError("recognition pose and bearing must be finite", field="recognition", value=r)
        self.recognitions.append(r)

    def names(self) -> list[str]:
        return sorted({r.name for r in self.recognitions})

    def at_node(self, node: int) -> list[Recognition]:
        return [r for r in self.recognitions if r.node == node]

    def nodes_seeing(self, name: str) -> list[int]:
        """The nodes ``name`` was recognised from, in order of the first recognition."""
        out: list[int] = []
        for r in self.recognitions:
            if r.name == name and r.node not in out:
                out.append(r.node)
        return out

    def rays(self, name: str) -> list[BearingObservation]:
        """One ray per node (its first recognition there): rays from one spot add no baseline."""
        seen: dict[int, Recognition] = {}
        for r in self.recognitions:
            if r.name == name:
                seen.setdefault(r.node, r)
        return [BearingObservation(r.camera_x, r.camera_y, r.bearing, r.camera_heading) for r in seen.values()]

    def position(self, name: str) -> Triangulation | BearingObservation | None:
        """The object's triangulated position (seen from two or more nodes with rays that
        cross), else its latest ray; None when never recognised."""
        rays = self.rays(name)
        if not rays:
            return None
        return triangulate(rays)

    def estimate_xy(self, name: str, fallback_range_m: float = 2.0) -> np.ndarray | None:
        """A point estimate: the triangulation, or ``fallback_range_m`` along the only ray."""
        p = self.position(name)
        if p is None:
            return None
        if isinstance(p, Triangulation):
            return np.asarray(p.position, float)
        return np.array([p.x + fallback_range_m * math.cos(p.bearing), p.y + fallback_range_m * math.sin(p.bearing)])
