"""The navigator's way to a goal: plan on the experience map, join the route, blame a stall.

The route is planned on the temporal map from the experience the laser track is at (else
RatSLAM's own) to the goal's, its map poses become the path the local laser planner
follows, and a stall (no progress for ``stall_s``) lowers the confidence of the links just
ahead and blocks the route points there for ``block_s`` (a closed door), then replans. A
mixin of :class:`tasks.agents.ratslam_navigator.RatSLAMNavigator`.
"""

from __future__ import annotations

import math

import numpy as np


class RouteFollowing:
    """Planning, joining the route and stall handling (state lives in RatSLAMNavigator)."""

    def _to_odom(self, p: np.ndarray) -> np.ndarray:
        """Map-frame point(s) (2,) or (k, 2) in the dead-reckoned frame, through the robot's pose in both."""
        mx, my, mth = self.pose
        ox, oy, oth = self.odom
        d = oth - mth
        c, s = math.cos(d), math.sin(d)
        q = np.asarray(p, float)
        dx, dy = q[..., 0] - mx, q[..., 1] - my
        return np.stack([ox + c * dx - s * dy, oy + s * dx + c * dy], axis=-1)

    def _start_experience(self) -> int:
        """Where to plan from: the laser track's tour experience while it holds, else RatSLAM's
        active experience (its own localisation)."""
        if self.tracker is not None and self.tracker.valid and self.tracker.anchor >= 0:
            return self.tracker.anchor
        return self.slam.experience_map.current

    def _plan(self, target: np.ndarray) -> None:
        """Plan on the temporal map to the goal's experience; the route's map poses become the path."""
        self._next_plan = self.time + self.config.replan_s
        exp, _ = self.places[self.goal]
        x, y, _ = self.pose
        route = self.slam.planner.route(exp, start=self._start_experience(), blocked=self._blocked_zones())
        if route is None:
            path = np.array([[x, y], target])
            self._route_exps = np.zeros(0, np.int64)
            self._route_s = math.nan
            self.reason = "no route"
        else:
            wp = route.waypoints
            # Join the route at its last experience near the robot among the first ones: a route
            # from a freshly made experience runs back along the robot's own trail to the last
            # place it recognised and then forward past the robot again; driving that loop would
            # make it turn back.
            # So the leading run of experiences made since the tour (that trail) is skipped, and
            # the route is joined at its last point near the robot within the window after it.
            taught = route.experiences < self._taught_experiences
            i0 = int(np.argmax(taught)) if self._taught_experiences and taught.any() and not taught[0] else 0
            head = wp[i0: i0 + self.config.join_window]
            d = np.hypot(head[:, 0] - x, head[:, 1] - y)
            near = np.flatnonzero(d < self.config.join_radius_m)
            if self.config.join_in_sight and near.size and self.tracker is not None and self.tracker.valid:
                # never join the route behind a wall (the corridor beside the room being left);
                # with nothing near in sight, start at the route's start (the experience in sight)
                near = near[self.tracker.in_sight((x, y), head[near])]
                if not near.size:
                    near = np.array([0])
            k = i0 + (int(near.max()) if near.size else int(np.argmin(d)))
            path = np.vstack([[x, y], wp[k:], target[None]])
            self._route_exps = route.experiences[k:]
            self._route_s = float(route.travel_time)
            if self.reason == "no route":
                self.reason = ""
        old = self.driver.remaining(x, y) if len(self.driver.path) else math.inf
        self.driver.set_path(path)
        new = self.driver.remaining(x, y)
        if new > old + 1.0:  # the route changed: progress is measured afresh
            self._best_remaining, self._best_time = new, self.time
        self.replans += 1

    def _blocked_zones(self) -> np.ndarray | None:
        """The zones stalls found shut and not yet expired, (k, 3) map x, y, radius, placed by
        their experiences' current map poses."""
        self._blocked = [z for z in self._blocked if z[3] > self.time]
        if not self._blocked:
            return None
        z = np.array(self._blocked)
        p = self.slam.experience_map.poses[z[:, 0].astype(np.int64)]
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        return np.column_stack([p[:, 0] + c * z[:, 1] - s * z[:, 2], p[:, 1] + s * z[:, 1] + c * z[:, 2], z[:, 4]])

    def _stalled(self) -> None:
        """No progress: the links just ahead on the route are reported as failed, the route points
        just ahead become blocked zones for ``block_s``, then replan."""
        em = self.slam.experience_map
        x, y, _ = self.pose
        exps = self._route_exps
        if len(exps) >= 2:
            p = em.poses[exps]
            d_route = np.hypot(p[:, 0] - x, p[:, 1] - y)
            ahead = np.flatnonzero(d_route < self.config.failure_reach_m)
            links = em.links()
            floor = 1.5 * em.config.link_min_confidence / max(em.config.link_failure_factor, 1e-9)
            if self.config.block_s > 0:
                # the way just ahead is shut (a closed door, a blocked passage): every link through
                # the route points 0.6-2.5 m ahead costs more for a while (the map has many
                # parallel links through a door), not only the few the route took
                keep = d_route[ahead] >= self.config.block_radius_m
                fresh = {int(exps[i]) for i in ahead[keep]}
                # one zone per experience, with the latest expiry (a zone counts once per link)
                self._blocked = [z for z in self._blocked if z[0] not in fresh] + \
                    [(e, 0.0, 0.0, self.time + self.config.block_s, self.config.block_radius_m) for e in sorted(fresh)]
            for i in ahead[:-1][: self.config.links_blamed]:
                a, b = int(exps[i]), int(exps[i + 1])
                sel = ((links["src"] == a) & (links["dst"] == b)) | ((links["src"] == b) & (links["dst"] == a))
                # lower the confidence; a tour link never so far that it is dropped (a closed door
                # opens again, and a link that is gone could never be planned over again), while a
                # link made since (a false view closure through a wall, say) goes as the paper's do
                if not sel.any():
                    continue
                kept = not self.config.drop_failed_links or (
                    self._tour_end_time is not None and float(links["time"][sel].min()) <= self._tour_end_time)
                if not kept or float(links["confidence"][sel].max()) > floor:
                    em.report_traversal(a, b, False)
                    self.link_failures += 1
        self._recover = self.config.recover_s
        self._stalls += 1
        if 0 < self.config.insist_after_stalls <= self._stalls:
            self._insist_until = self.time + self.config.insist_s
        self._history.clear()
        self._best_remaining, self._best_time = math.inf, self.time
        self._next_plan = self.time  # replan now

    def local_view(self) -> dict[str, np.ndarray] | None:
        """What the local planner works on now, all in the odometry frame (for inspecting a
        delivery step by step): the robot's pose, the laser evidence grid and its corner, the
        local path, the map route and the blocked zones carried into that frame. None before
        the grid has its first scan. ``route_experiences``: the
        experiences of the route's points after the first (the robot) and before the last (the goal)."""
        lp = self.local
        if lp.origin is None:
            return None
        route = np.asarray(self.driver.path, float).reshape(-1, 2)
        zones = self._blocked_zones()
        zones = np.zeros((0, 3)) if zones is None else np.column_stack([self._to_odom(zones[:, :2]), zones[:, 2]])
        # copies: the pose and the grid change in place as the robot drives
        return {"pose": np.array(self.odom, float), "evidence": lp.ev.copy(), "origin": np.array(lp.origin, float),
                "resolution": float(lp.cfg.resolution), "occupied": float(lp.cfg.occupied),
                "local_path": np.asarray(lp.path, float).reshape(-1, 2),
                "route": self._to_odom(route) if len(route) else route,
                "route_experiences": np.asarray(self._route_exps, np.int64).copy(), "zones": zones}
