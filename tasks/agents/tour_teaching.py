"""The navigator's guided tour: what the teacher's words and the laser add to the map.

The guide drives the robot (its command is the teacher's joystick) and names the place the
robot stands at; the navigator labels its active experience with the name (a place named
again closes the loop to its first lesson). On the tour's second pass a laser scan that
matches experiences made long before closes a loop with the measured offset, registered
pairwise to the one old experience whose own scan it matches (the passes of a look-alike
cubicle aisle, which views alone left 1.5-2.5 m apart, line up). A mixin of
:class:`tasks.agents.ratslam_navigator.RatSLAMNavigator`.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import numpy as np

from ratslam.experience_map import wrap_angle
from tasks.agents.scan_tracking import advance, compose, relative
from tasks.wrappers import scorer_info


class TourTeaching:
    """Teaching on the guided tour (the navigator's state lives in RatSLAMNavigator)."""

    def place_position(self, name: str) -> np.ndarray:
        """Where a taught place is now in the (relaxing) map: its experience composed with the offset."""
        exp, off = self.places[name]
        x, y, th = self.slam.experience_map.poses[exp]
        c, s = math.cos(th), math.sin(th)
        return np.array([x + c * off[0] - s * off[1], y + s * off[0] + c * off[1]])

    def teach(self, name: str) -> None:
        """The guide says the robot stands at ``name``: remember the active experience and the offset.
        A place named again (the tour comes back through its places and ends where it began)
        is a loop closure on the teacher's word, with ``retaught_closures``."""
        em = self.slam.experience_map
        if em.current < 0:
            return
        if name in self.places:
            # the first lesson stands; the robot is back at it, so the map continues from there
            if self.config.retaught_closures:
                exp, off = self.places[name]
                dth = wrap_angle(float(self.pose[2]) - float(em.poses[exp, 2]))
                if em.close_loop(exp, np.array([off[0], off[1], dth]), self.slam.time) == exp:
                    self.retaught += 1
                    self._fixed_at(exp, np.array([off[0], off[1], dth]))
            return
        self.places[name] = (int(em.current), em.rel[:2].copy())

    def _tour_closure(self) -> None:
        """A second pass of the tour: where the laser matches the scans of experiences made long
        before, close the loop with the measured offset (the passes of a look-alike aisle,
        which views alone leave apart, are pulled together)."""
        em = self.slam.experience_map
        n = self.tracker.n_refs
        usable = em.experience_times[:n] < self.slam.time - self.config.tour_closure_age_s
        if not usable.any() or em.current < 0:
            return
        est = self.slam.robot_map_pose
        found = self.tracker.locate(self._last_laser, em.poses[:n], est, usable, runner_up_within=self.config.tour_closure_m)
        if found is None:
            return
        fix, frac, target = found
        margin = self.config.tour_closure_margin
        unique = margin <= 0 or frac - self.tracker.last_runner_up >= margin
        if not (unique and frac >= self.config.tour_closure_inliers
                and math.hypot(fix[0] - est[0], fix[1] - est[1]) <= self.config.tour_closure_m):
            return
        if self.config.tour_closure_pair_inliers > 0:
            paired = self._pair_closure(usable, fix)
            if paired is None:
                return
            target, fix = paired
        if abs(float(wrap_angle(fix[2] - est[2]))) > self.config.tour_closure_turn_rad:
            return
        if self._drifted_too_far(fix):
            self.tour_closures_drifted += 1
            return
        offset = relative(em.poses[target], fix)
        em.close_loop(target, offset, self.slam.time)
        self.tour_laser_closures += 1
        self._fixed_at(target, offset)

    def _fixed_at(self, experience: int, offset: np.ndarray) -> None:
        """A closure put the robot at ``offset`` in ``experience``'s frame: odometry carries it from here."""
        self._last_fix = (int(experience), np.array(offset, float))
        self._driven_since_fix = 0.0

    def _carry_last_fix(self, v: float, w: float) -> None:
        """One odometry step of the last closure's fix (its experience's frame moves with the map)."""
        if self._last_fix is not None:
            advance(self._last_fix[1], v, w, self.frame_dt)
            self._driven_since_fix += abs(v) * self.frame_dt

    def _drifted_too_far(self, fix: np.ndarray) -> bool:
        """``fix`` lies farther from where odometry carried the last closure's fix than odometry
        can drift over the way driven since (``tour_closure_drift``): a look-alike, not a loop."""
        cfg = self.config
        if cfg.tour_closure_drift <= 0 or self._last_fix is None:
            return False
        exp, rel = self._last_fix
        carried = compose(self.slam.experience_map.poses[exp], rel)
        allowed = cfg.tour_closure_drift_floor_m + cfg.tour_closure_drift * self._driven_since_fix
        return math.hypot(fix[0] - carried[0], fix[1] - carried[1]) > allowed

    def _pair_closure(self, usable: np.ndarray, fix: np.ndarray) -> tuple[int, np.ndarray] | None:
        """The old experience near ``fix`` (with ``tour_closure_in_sight``, in sight of it in the
        local map the fit was made in) whose own scan the live one matches best, and the pairwise
        fit; None when none explains ``tour_closure_pair_inliers`` of the scan, the
        fit leaves the translation unpinned (a corridor) or it strays from ``fix``. Where the
        map is bent, the local map holds two copies of a wall, and its fit can be a metre off
        as seen from every single experience: on the full tours of seeds 0-4, most closures
        over 0.5 m wrong matched their target's own scan with under 10% of the scan, and the
        wrong pairwise fits left pinned under 0.002 (correct ones: a median of 0.2)."""
        cfg = self.config
        poses = self.slam.experience_map.poses[: self.tracker.n_refs]
        d = np.hypot(poses[:, 0] - fix[0], poses[:, 1] - fix[1])
        cand = np.flatnonzero(usable & (d < cfg.tour_closure_pair_radius_m))
        if cfg.tour_closure_in_sight:  # the closure is a link, and the planner drives links straight
            cand = cand[self.tracker.in_sight(fix[:2], poses[cand, :2], self.tracker.last_local)]
        if len(cand) == 0:
            return None
        cand = cand[np.argsort(d[cand])][: cfg.tour_closure_pair_tries]
        out, frac, pinned = self.tracker.match_each(self._last_laser, poses, cand, fix)
        j = int(np.argmax(frac))
        if frac[j] < cfg.tour_closure_pair_inliers or pinned[j] < cfg.tour_closure_pair_pinned \
                or math.hypot(out[j, 0] - fix[0], out[j, 1] - fix[1]) > cfg.tour_closure_pair_m:
            return None
        return int(cand[j]), out[j]

    def _first_view(self, obs: Mapping[str, np.ndarray]) -> None:
        if obs.get("laser") is not None:
            self._last_laser = np.asarray(obs["laser"], np.float64)
        img = obs[self.config.camera]
        self.slam.on_image(img[..., 0] if img.ndim == 3 and img.shape[2] == 1 else img, self.time)
        self._track(0.0, 0.0)

    def run_tour(self, env, start: str | None = None, time_limit_s: float = 3600.0, seed: int | None = None,
                 on_step: Callable[[Mapping[str, Any]], None] | None = None) -> dict:
        """Drive the guided tour through ``env`` (the guide's command is the teacher's joystick).
        ``on_step`` is handed each step's ``info`` after the navigator has seen the step (a
        scorer's hook, e.g. to record the ground truth where each experience was made)."""
        opts: dict[str, Any] = {"tour": True, "time_limit_s": time_limit_s}
        if start is not None:
            opts["start"] = start
        obs, info = env.reset(seed=seed, options=opts)
        self._touring = True
        self._first_view(obs)
        if info.get("tour_place"):
            self.teach(info["tour_place"])
        if on_step is not None:
            on_step(scorer_info(env, info))
        steps = 0
        while True:
            command = info["guide_action"]
            obs, _, terminated, truncated, info = env.step(command)
            self.observe(obs)
            steps += 1
            if info.get("tour_place"):
                self.teach(info["tour_place"])
            if on_step is not None:
                on_step(scorer_info(env, info))
            if terminated or truncated:  # the guide declared the tour over, or its time ran out
                break
        completed = bool(command["deliver"])  # the guide said the tour is over (not the env's verdict)
        self._taught_experiences = self.slam.n_experiences
        self._tour_end_time = float(self.slam.time)
        self._touring = False
        pc = self.slam.pose_cells
        if pc.config.inject_energy != self.config.inject_energy:
            from dataclasses import replace

            pc.config = replace(pc.config, inject_energy=self.config.inject_energy)
        em = self.slam.experience_map
        if self.config.freeze_tour_map:
            em.freeze()
        if self.tracker is not None and 0 <= em.current < self.tracker.n_refs:
            self.tracker.seed(em.current, em.rel)
        missing = [n for n in self.place_names if n not in self.places]
        return {"steps": steps, "taught": sorted(self.places), "missing": missing,
                "experiences": self.slam.n_experiences, "templates": self.slam.n_templates,
                "completed": completed}
