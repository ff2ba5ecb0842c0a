"""Laser scan tracking: ICP and the tracker against scans ray-cast in a known 2-D room."""

import math

import numpy as np
import pytest

from tasks.agents.scan_tracking import (ScanTracker, ScanTrackerConfig, cloud_normals, icp, pinned_correction, plane_icp,
                                       relative, scan_points, translation_constraint)
from tasks.errors import TaskError

ANGLES = np.deg2rad(np.linspace(-90.0, 90.0, 181))
FORWARD = 0.16

# an L-shaped room with a few boxes (segments x0, y0, x1, y1): not symmetric, so a scan fixes the pose
SEGMENTS = np.array([
    (0, 0, 12, 0), (12, 0, 12, 5), (12, 5, 6, 5), (6, 5, 6, 9), (6, 9, 0, 9), (0, 9, 0, 0),
    (2, 2, 3, 2), (3, 2, 3, 2.6), (3, 2.6, 2, 2.6), (2, 2.6, 2, 2),
    (8, 1, 9.5, 1), (9.5, 1, 9.5, 1.4), (9.5, 1.4, 8, 1.4), (8, 1.4, 8, 1),
    (1.5, 6.5, 2.5, 7.5),
], float)


# a straight corridor 2.5 m wide and 60 m long: no scan inside it sees an end wall
CORRIDOR = np.array([(0, 0, 60, 0), (0, 2.5, 60, 2.5)], float)


def cast(pose, max_range=8.0, segments=SEGMENTS):
    """Ranges of the 181 beams from the laser of a robot at ``pose`` (exact ray-segment hits)."""
    x, y, th = pose
    ox, oy = x + FORWARD * math.cos(th), y + FORWARD * math.sin(th)
    d = np.stack([np.cos(th + ANGLES), np.sin(th + ANGLES)], axis=1)[:, None, :]
    a, b = segments[None, :, :2], segments[None, :, 2:]
    e = b - a
    denom = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    w = a - np.array([ox, oy])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / denom
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    r = np.where(hit, t, np.inf).min(axis=1)
    return np.minimum(r, max_range)


def test_icp_recovers_a_known_offset():
    ref_pose = np.array([4.0, 2.5, 0.3])
    true = np.array([4.7, 2.2, 0.45])
    from scipy.spatial import cKDTree

    ref = scan_points(cast(ref_pose), ANGLES, FORWARD, 8.0)
    c, s = math.cos(ref_pose[2]), math.sin(ref_pose[2])
    world = np.column_stack([ref_pose[0] + c * ref[:, 0] - s * ref[:, 1], ref_pose[1] + s * ref[:, 0] + c * ref[:, 1]])
    live = scan_points(cast(true), ANGLES, FORWARD, 8.0)
    out, frac = icp(live, cKDTree(world), world, np.array([ref_pose]), 20, 1.0, 0.1, 0.12)
    assert math.hypot(out[0, 0] - true[0], out[0, 1] - true[1]) < 0.05
    assert abs(out[0, 2] - true[2]) < math.radians(1.5)
    assert frac[0] > 0.8


def _tracker_with_tour(config=None):
    """A tracker whose 'experiences' lie every 0.5 m along a path through the room."""
    xs = np.arange(1.0, 11.0, 0.5)
    poses = [np.array([x, 3.6, 0.0]) for x in xs] + [np.array([x, 3.2, math.pi]) for x in xs[::-1]]
    poses += [np.array([3.5, y, math.pi / 2]) for y in np.arange(4.0, 8.0, 0.5)]
    poses = np.array(poses)
    tr = ScanTracker(ANGLES, config or ScanTrackerConfig(track_every_s=0.1, search_every_s=0.1))
    for i, p in enumerate(poses):
        tr.add_reference(i, cast(p))
    return tr, poses


def _drive(tr, pose, metres, step=0.05):
    """The robot drives ``metres`` straight ahead (the tracker told by exact odometry); its new true pose."""
    pose = np.array(pose, float)
    for _ in range(int(round(metres / step))):
        tr.integrate(step / 0.1, 0.0, 0.1)
        pose[:2] += step * np.array([math.cos(pose[2]), math.sin(pose[2])])
    return pose


def test_tracker_search_corrects_a_metre_and_a_half_error_once_confirmed():
    """A search proposes the jump; a search from the same spot does not confirm it (the same
    scan again is no evidence), one from 0.6 m on does."""
    tr, poses = _tracker_with_tour()
    true = np.array([7.3, 3.9, 0.1])
    wrong = true + np.array([-1.5, 0.4, 0.08])
    k = int(np.argmin(np.hypot(poses[:, 0] - wrong[0], poses[:, 1] - wrong[1])))
    tr.seed(k, relative(poses[k], wrong))
    tr.update(0.0, cast(true), poses)
    assert tr.jumps == 0  # one search proposes the jump ...
    for t in (0.2, 0.4, 0.6):
        assert not tr.update(t, cast(true), poses)  # ... searches from where it stands do not confirm it ...
    true = _drive(tr, true, 0.6)
    assert tr.update(0.8, cast(true), poses)  # ... the next search after driving on does
    est = tr.pose(poses)
    assert math.hypot(est[0] - true[0], est[1] - true[1]) < 0.08
    assert abs(est[2] - true[2]) < math.radians(2.0)
    assert tr.jumps <= 1


def test_a_proposal_older_than_confirm_within_m_is_dropped_unconfirmed():
    """The same error as above: with confirm_within_m 2 the proposal survives 1.2 m of driving
    (and the search there confirms it), but not 2.5 m (the search there proposes afresh)."""
    for metres, confirmed in ((1.2, True), (2.5, False)):
        tr, poses = _tracker_with_tour(ScanTrackerConfig(track_every_s=0.1, search_every_s=0.1, confirm_within_m=2.0))
        true = np.array([5.3, 3.9, 0.1])
        wrong = true + np.array([-1.5, 0.4, 0.08])
        k = int(np.argmin(np.hypot(poses[:, 0] - wrong[0], poses[:, 1] - wrong[1])))
        tr.seed(k, relative(poses[k], wrong))
        tr.update(0.0, cast(true), poses)
        assert tr.proposal_pending
        true = _drive(tr, true, metres)
        assert tr.proposal_pending == confirmed
        assert tr.update(1.0, cast(true), poses) == confirmed and tr.jumps == int(confirmed)
        assert tr.proposal_pending != confirmed


def test_tracker_follows_odometry_and_keeps_locked():
    tr, poses = _tracker_with_tour()
    pose = np.array([2.0, 3.5, 0.0])
    k = int(np.argmin(np.hypot(poses[:, 0] - pose[0], poses[:, 1] - pose[1])))
    tr.seed(k, relative(poses[k], pose))
    rng = np.random.default_rng(3)
    t = 0.0
    for _ in range(60):  # drive 6 m east with odometry reading 5 % long and a heading bias
        v, w, dt = 0.5, 0.02, 0.2
        th = pose[2] + 0.5 * w * dt
        pose = pose + np.array([v * dt * math.cos(th), v * dt * math.sin(th), w * dt])
        tr.integrate(1.05 * v, w + 0.03, dt)
        t += dt
        tr.update(t, cast(pose) + rng.normal(0.0, 0.01, len(ANGLES)), poses)
    est = tr.pose(poses)
    assert tr.valid and tr.fixes > 20
    assert math.hypot(est[0] - pose[0], est[1] - pose[1]) < 0.1


def test_no_fix_where_the_scan_does_not_fit():
    tr, poses = _tracker_with_tour(ScanTrackerConfig(track_every_s=0.1, search_every_s=0.1, lost_after_m=1.0))
    tr.seed(5, np.zeros(3))
    garbage = np.random.default_rng(0).uniform(0.3, 7.0, len(ANGLES))
    assert not tr.update(0.0, garbage, poses)
    tr.integrate(0.5, 0.0, 3.0)  # 1.5 m without a fix: lost
    assert not tr.valid


def test_config_and_reference_errors():
    with pytest.raises(TaskError, match="accept_inliers"):
        ScanTrackerConfig(accept_inliers=1.5)
    with pytest.raises(TaskError, match="iterations"):
        ScanTrackerConfig(iterations=0)
    tr = ScanTracker(ANGLES)
    with pytest.raises(TaskError, match="experience order"):
        tr.add_reference(3, cast((1.0, 1.0, 0.0)))


def test_the_anchor_is_the_nearest_experience_in_sight_not_the_one_behind_a_wall():
    from scipy.spatial import cKDTree

    tr = ScanTracker(ANGLES)
    wall = np.column_stack([np.arange(-3.0, 3.0, 0.05), np.zeros(120)])  # a wall along y = 0
    tr._tree = cKDTree(wall)
    poses = np.array([[0.0, 0.6, 0.0],    # behind the wall, 0.9 m away
                      [1.4, -0.3, 0.0]])  # on the robot's side, 1.4 m away
    assert tr._visible_anchor(poses, np.array([0.0, -0.3, 0.0])) == 1
    assert list(tr.in_sight((0.0, -0.3), [(0.0, 0.6), (1.4, -0.3), (4.0, -2.0), (4.0, 2.0)])) == [False, True, True, False]


def test_locate_registers_once_and_reports_the_best_fit_elsewhere():
    tr, poses = _tracker_with_tour()
    true = np.array([5.2, 3.3, 0.05])
    usable = np.ones(len(poses), bool)
    fix, frac, anchor = tr.locate(cast(true), poses, true + np.array([0.6, -0.3, 0.0]), usable)
    assert math.hypot(fix[0] - true[0], fix[1] - true[1]) < 0.08 and frac > 0.8
    assert math.hypot(*(poses[anchor, :2] - true[:2])) < 0.6
    assert tr.last_runner_up < frac - 0.1  # the asymmetric room has no look-alike place
    assert tr.anchor == -1 and tr.fixes == 0  # no tracking state was touched
    assert tr.locate(cast(true), poses, true, np.zeros(len(poses), bool)) is None


def test_relocalise_finds_the_robot_anywhere_on_the_map():
    tr, poses = _tracker_with_tour()
    tr.seed(0, np.zeros(3))  # believes it is at the first experience, 6 m away, facing the other way
    true = np.array([7.6, 3.1, 2.9])
    assert tr.relocalise(cast(true), poses)
    est = tr.pose(poses)
    assert math.hypot(est[0] - true[0], est[1] - true[1]) < 0.08
    assert tr.relocalisations == 1 and tr.valid
    garbage = np.random.default_rng(1).uniform(0.3, 7.0, len(ANGLES))
    assert not tr.relocalise(garbage, poses)


def test_a_fix_that_turns_the_heading_is_a_jump_to_confirm():
    """Odometry's heading drifts slowly, so a fix that turns it by more than ``local_turn_rad``
    is taken only once the next search confirms it (a look-alike fit can agree on position,
    not on heading). Here the gate is set at 0.05 rad and the estimate is 0.2 rad off."""
    tr, poses = _tracker_with_tour(ScanTrackerConfig(track_every_s=0.1, search_every_s=0.1, local_turn_rad=0.05))
    true = np.array([6.1, 3.4, 0.05])
    wrong = true + np.array([0.0, 0.0, 0.2])
    k = int(np.argmin(np.hypot(poses[:, 0] - true[0], poses[:, 1] - true[1])))
    tr.seed(k, relative(poses[k], wrong))
    assert not tr.update(0.0, cast(true), poses)
    assert abs(tr.pose(poses)[2] - wrong[2]) < 1e-9  # proposed, not taken
    true = _drive(tr, true, 0.6)
    assert tr.update(0.2, cast(true), poses)
    est = tr.pose(poses)
    assert abs(est[2] - true[2]) < math.radians(2.0) and tr.jumps == 1
    assert math.hypot(est[0] - true[0], est[1] - true[1]) < 0.08


def test_only_a_search_confirms_a_jump():
    """What the tracker's rule says (by default): a jump proposed at a search waits for a later
    search from another viewpoint (``confirm_moved_m``: a robot standing still sees the same scan
    and ICP falls into the same fit); the tracking steps between (ICP from the estimate alone)
    neither take nor confirm it. Searches every 3 s, tracking every 0.5 s; the estimate is
    0.2 rad off in heading. With ``jump_needs_search`` off a tracking step 0.5 s after the
    proposal took it (a wrong fit taken so on waking: docs/delivery-history.md, "One driver")."""
    tr, poses = _tracker_with_tour(ScanTrackerConfig(track_every_s=0.5, search_every_s=3.0, local_turn_rad=0.05))
    true = np.array([6.1, 3.4, 0.05])
    wrong = true + np.array([0.0, 0.0, 0.2])
    k = int(np.argmin(np.hypot(poses[:, 0] - true[0], poses[:, 1] - true[1])))
    tr.seed(k, relative(poses[k], wrong))
    assert not tr.update(0.0, cast(true), poses)  # the search proposes the jump
    for t in np.arange(0.5, 6.01, 0.5):  # standing still: tracking steps and a search, the same fit, not taken
        tr.update(t, cast(true), poses)
        assert abs(tr.pose(poses)[2] - wrong[2]) < 1e-9 and tr.jumps == 0
    for t in (6.5, 7.0, 7.5, 8.0, 8.5):  # driving on: tracking steps, the same fit, not taken
        true = _drive(tr, true, 0.15)
        tr.update(t, cast(true), poses)
        assert tr.jumps == 0
    assert tr.update(9.0, cast(true), poses)  # the next search, 0.75 m on, finds it again: taken
    est = tr.pose(poses)
    assert abs(est[2] - true[2]) < math.radians(2.0) and tr.jumps == 1


def test_locate_rivals_can_be_limited_to_the_callers_prior():
    tr, poses = _tracker_with_tour()
    true = np.array([5.2, 3.3, 0.05])
    usable = np.ones(len(poses), bool)
    tr.locate(cast(true), poses, true, usable)
    anywhere = tr.last_runner_up
    tr.locate(cast(true), poses, true, usable, runner_up_within=0.5)
    assert anywhere > 0.0 and tr.last_runner_up == 0.0  # every other fit lies farther than 0.5 m away


def _world_cloud(pose, segments=SEGMENTS):
    """The scan taken at ``pose`` as points in the room's frame, and their index."""
    from scipy.spatial import cKDTree

    pts = scan_points(cast(pose, segments=segments), ANGLES, FORWARD, 8.0)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    world = np.column_stack([pose[0] + c * pts[:, 0] - s * pts[:, 1], pose[1] + s * pts[:, 0] + c * pts[:, 1]])
    return world, cKDTree(world)


def test_cloud_normals_are_perpendicular_to_the_walls():
    world, tree = _world_cloud(np.array([20.0, 1.2, 0.0]), CORRIDOR)
    n = cloud_normals(world, tree)
    ok = np.isfinite(n[:, 0])
    assert ok[np.abs(world[:, 0] - 20.0) < 4.0].all()  # near the robot the hits lie close together
    assert not ok.all()  # at grazing incidence far off they lie over 0.25 m apart: no normal
    assert np.allclose(np.abs(n[ok, 1]), 1.0, atol=1e-6)  # both walls run along x
    assert np.allclose(np.linalg.norm(n[ok], axis=1), 1.0)
    lone = np.array([[0.0, 0.0], [5.0, 5.0]])
    from scipy.spatial import cKDTree
    assert np.isnan(cloud_normals(lone, cKDTree(lone))).all()  # no neighbours, no normal


def test_translation_constraint_is_near_zero_in_a_corridor_and_not_in_a_room():
    """Two scans of a corridor fit equally well anywhere along it; the room's walls and boxes
    pin the fit in every direction."""
    pose = np.array([20.0, 1.2, 0.0])
    world, tree = _world_cloud(pose, CORRIDOR)
    live = scan_points(cast(pose, segments=CORRIDOR), ANGLES, FORWARD, 8.0)
    in_corridor = translation_constraint(live, pose, tree, cloud_normals(world, tree), 0.12)
    room_pose = np.array([4.0, 3.0, 0.3])
    world, tree = _world_cloud(room_pose)
    live = scan_points(cast(room_pose), ANGLES, FORWARD, 8.0)
    in_room = translation_constraint(live, room_pose, tree, cloud_normals(world, tree), 0.12)
    assert in_corridor < 0.005 < 0.05 < in_room
    assert translation_constraint(np.zeros((0, 2)), pose, tree, cloud_normals(world, tree), 0.12) == 0.0


def test_match_each_registers_to_each_experience_alone():
    """Pairwise registration to single experiences' scans: the one the robot stands near
    recovers the offset and pins it; a corridor scan matches but pins nothing along it."""
    tr, poses = _tracker_with_tour()
    true = np.array([5.2, 3.3, 0.05])
    near = int(np.argmin(np.hypot(poses[:, 0] - true[0], poses[:, 1] - true[1]) + 5 * (np.cos(poses[:, 2]) < 0)))
    start = true + np.array([0.3, -0.2, 0.04])
    out, frac, pinned = tr.match_each(cast(true), poses, np.array([near]), start)
    assert math.hypot(out[0, 0] - true[0], out[0, 1] - true[1]) < 0.05 and frac[0] > 0.8 and pinned[0] > 0.05

    corridor = ScanTracker(ANGLES)
    exps = np.array([[10.0, 1.2, 0.0], [30.0, 1.2, 0.0]])
    for i, p in enumerate(exps):
        corridor.add_reference(i, cast(p, segments=CORRIDOR))
    out, frac, pinned = corridor.match_each(cast(np.array([11.0, 1.25, 0.0]), segments=CORRIDOR), exps,
                                            np.array([0, 1]), np.array([10.2, 1.3, 0.0]))
    assert frac[0] > 0.9 and pinned[0] < 0.005  # it fits ...
    assert abs(out[0, 0] - 11.0) > 0.5  # ... 0.8 m off along the corridor: its scan says nothing about x
    assert frac[1] == 0.0 and pinned[1] == 0.0  # the one 20 m on shares no wall with the live scan
    garbage = np.full(len(ANGLES), np.inf)
    out, frac, pinned = corridor.match_each(garbage, exps, np.array([0]), exps[0])
    assert frac[0] == 0.0 and pinned[0] == 0.0 and np.allclose(out[0], exps[0])


def test_pinned_correction_keeps_the_estimate_along_unpinned_directions():
    """Closed form: information pinning only y (and a rotated case) keeps x from the estimate."""
    est, fix = np.array([1.0, 2.0, 0.1]), np.array([1.3, 2.2, 0.15])
    out = pinned_correction(est, fix, np.diag([0.001, 0.4]), 0.01)
    assert np.allclose(out, [1.0, 2.2, 0.15])
    assert np.allclose(pinned_correction(est, fix, np.diag([0.3, 0.4]), 0.01), fix)  # a room: the whole fix
    assert np.allclose(pinned_correction(est, fix, np.diag([0.3, 0.4]), 0.0), fix)
    assert np.allclose(pinned_correction(est, fix, np.zeros((2, 2)), 0.01), [1.0, 2.0, 0.15])  # nothing pinned
    u = np.array([math.cos(0.5), math.sin(0.5)])  # a wall normal at 0.5 rad: only that component moves
    out = pinned_correction(est, fix, 0.3 * np.outer(u, u), 0.01)
    assert np.allclose(out[:2] - est[:2], u * (u @ (fix[:2] - est[:2])))


def _corridor_track(local_pinned: float) -> np.ndarray:
    """A corridor toured from x 12 to 16 only, so its local map ends at x 24 while the robot at
    x 20 sees the walls out to 28: a fit's unmatched far end drags it back along the corridor.
    Returns the pose after three local fixes from an estimate 0.2 m ahead and 0.15 m aside."""
    exps = np.array([[x, 1.2, 0.0] for x in np.arange(12.0, 16.01, 0.5)])
    tr = ScanTracker(ANGLES, ScanTrackerConfig(track_every_s=0.1, search_every_s=100.0, local_pinned=local_pinned))
    for i, p in enumerate(exps):
        tr.add_reference(i, cast(p, segments=CORRIDOR))
    true = np.array([20.0, 1.2, 0.0])
    tr.seed(len(exps) - 1, relative(exps[-1], true + np.array([0.2, 0.15, 0.0])))
    for t in (0.0, 0.2, 0.4):
        assert tr.update(t, cast(true, segments=CORRIDOR), exps)
    return tr.pose(exps)


def test_a_local_fix_in_a_corridor_corrects_only_across_it():
    """Along a corridor the walls pin nothing: the odometry estimate stands there instead of
    wherever ICP slid to, and the offset across the corridor is corrected."""
    p = _corridor_track(ScanTrackerConfig().local_pinned)
    assert abs(p[1] - 1.2) < 0.02     # across: corrected
    assert abs(p[0] - 20.2) < 0.02    # along: the estimate's
    slid = _corridor_track(0.0)       # unpinned, the fit slides 0.4 m back
    assert abs(slid[1] - 1.2) < 0.02 and slid[0] < 20.0


def test_a_wall_seen_from_afar_still_blocks_the_line_of_sight():
    """Hits on a wall seen from a distance lie ~0.25 m apart; a line crossing between two of
    them is blocked at the default gap and slips through at 0.08 m."""
    from scipy.spatial import cKDTree

    wall = np.column_stack([np.arange(-3.0, 3.01, 0.25), np.zeros(25)])  # sparse hits along y = 0
    origin, target = (0.12, -1.0), [(0.12, 1.0)]
    assert not ScanTracker(ANGLES).in_sight(origin, target, cKDTree(wall))[0]
    assert ScanTracker(ANGLES, ScanTrackerConfig(sight_gap_m=0.08)).in_sight(origin, target, cKDTree(wall))[0]


def test_the_anchor_search_looks_past_a_crowd_of_experiences_behind_a_wall():
    """Many passes of the corridor behind the wall put 20 experiences nearer than the one in
    the robot's room: with 8 candidates the anchor fell behind the wall, with the default 32
    it is the one in sight."""
    from scipy.spatial import cKDTree

    wall = np.column_stack([np.arange(-4.0, 4.0, 0.05), np.zeros(160)])
    behind = np.column_stack([np.linspace(-0.6, 0.6, 20), np.full(20, 0.7), np.zeros(20)])
    poses = np.vstack([behind, [[1.8, -0.4, 0.0]]])
    fix = np.array([0.0, -0.4, 0.0])
    tr = ScanTracker(ANGLES)
    assert tr._visible_anchor(poses, fix, cKDTree(wall)) == 20
    few = ScanTracker(ANGLES, ScanTrackerConfig(anchor_candidates=8, anchor_search_m=1e-3))
    assert few._visible_anchor(poses, fix, cKDTree(wall)) < 20
    # past the nearest candidates, the search goes on over all within anchor_search_m
    assert ScanTracker(ANGLES, ScanTrackerConfig(anchor_candidates=8))._visible_anchor(poses, fix, cKDTree(wall)) == 20
    crowd = np.column_stack([np.repeat(np.linspace(-1.0, 1.0, 25), 4), np.tile([0.5, 0.7, 0.9, 1.1], 25), np.zeros(100)])
    poses = np.vstack([crowd, [[1.8, -0.4, 0.0]]])  # 100 behind the wall nearer than the one in the room
    assert tr._visible_anchor(poses, fix, cKDTree(wall)) == 100
    assert ScanTracker(ANGLES, ScanTrackerConfig(anchor_search_m=1.5))._visible_anchor(poses, fix, cKDTree(wall)) < 100


def _seen_all_round(pose):
    """What a robot at ``pose`` saw all round it (two half scans, front and back) as points in
    its own frame: the navigator's laser grid, carried by odometry."""
    x, y, th = pose
    pts = []
    for turn in (0.0, math.pi):
        p = scan_points(cast(np.array([x, y, th + turn])), ANGLES, FORWARD, 8.0)
        c, s = math.cos(turn), math.sin(turn)
        pts.append(np.column_stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]]))
    return np.vstack(pts)


def test_a_jump_must_fit_what_the_robot_saw_all_round_it():
    """The track is 1.5 m off and the scan ahead fits the true pose. When the obstacles seen
    all round (``history``) fit there too, the confirmed jump is taken; when they fit where the
    track has it (a twin of a wall with a gap, seen through one half scan), it is refused and
    the track stays; without ``history_m`` the history is not asked for."""
    true = np.array([7.3, 3.9, 0.1])
    wrong = true + np.array([-1.5, 0.4, 0.08])
    # the robot stands still here: confirmation from another viewpoint is off, the history is what is tested
    cfg = ScanTrackerConfig(track_every_s=0.1, search_every_s=0.1, history_m=4.0, confirm_moved_m=0.0)
    for seen_at, moves in ((true, True), (wrong, False)):
        tr, poses = _tracker_with_tour(cfg)
        k = int(np.argmin(np.hypot(poses[:, 0] - wrong[0], poses[:, 1] - wrong[1])))
        tr.seed(k, relative(poses[k], wrong))
        seen = _seen_all_round(seen_at)
        history = lambda radius: seen[np.hypot(seen[:, 0], seen[:, 1]) < radius]  # noqa: E731
        for t in (0.0, 0.2, 0.4):
            tr.update(t, cast(true), poses, history=history)
        est = tr.pose(poses)
        there, here = tr.last_history
        if moves:
            assert tr.jumps == 1 and math.hypot(est[0] - true[0], est[1] - true[1]) < 0.08 and there > here
        else:
            assert tr.jumps == 0 and math.hypot(est[0] - true[0], est[1] - true[1]) > 1.0 and there < here
    tr, poses = _tracker_with_tour(ScanTrackerConfig(track_every_s=0.1, search_every_s=0.1, confirm_moved_m=0.0))
    k = int(np.argmin(np.hypot(poses[:, 0] - wrong[0], poses[:, 1] - wrong[1])))
    tr.seed(k, relative(poses[k], wrong))
    for t in (0.0, 0.2):
        tr.update(t, cast(true), poses, history=lambda radius: pytest.fail("history asked for while off"))
    assert tr.jumps == 1
    with pytest.raises(TaskError, match="history_m"):
        ScanTrackerConfig(history_m=-1.0)


def test_relocalise_in_a_corridor_keeps_the_priors_heading():
    """A corridor's scan fits as well turned round; relocalising, the fit facing the way the
    prior faces wins, not the one facing back at the same place."""
    exps = np.array([[x, 1.25, th] for x in np.arange(10.0, 30.01, 1.0) for th in (0.0, math.pi)])
    true = np.array([20.3, 1.1, 0.1])
    for prior_heading, want in ((0.1, 0.1), (0.1 + math.pi, 0.1 + math.pi)):
        tr = ScanTracker(ANGLES, ScanTrackerConfig())  # no track yet: the prior decides
        for i, p in enumerate(exps):
            tr.add_reference(i, cast(p, segments=CORRIDOR))
        prior = np.array([20.0, 1.2, prior_heading])
        assert tr.relocalise(cast(true, segments=CORRIDOR), exps, prior)
        est = tr.pose(exps)
        assert abs((est[2] - want + math.pi) % (2 * math.pi) - math.pi) < 0.1, est
        assert abs(est[1] - (true[1] if want == 0.1 else 2.5 - true[1])) < 0.1


def test_relocalise_keeps_a_valid_track_whose_own_place_fits_as_well_as_any():
    """In a corridor every place along it fits the scan alike. A valid track at the right place
    stays there (refined), whatever RatSLAM's pose (the prior) says; a fresh tracker takes the
    tie nearest the prior, as before."""
    exps = np.array([[x, 1.25, th] for x in np.arange(10.0, 30.01, 1.0) for th in (0.0, math.pi)])
    true = np.array([20.3, 1.1, 0.1])
    prior = np.array([14.0, 1.2, 0.1])  # RatSLAM's pose, 6 m off along the corridor
    scan = cast(true, segments=CORRIDOR)

    def tracker():
        tr = ScanTracker(ANGLES, ScanTrackerConfig())
        for i, p in enumerate(exps):
            tr.add_reference(i, cast(p, segments=CORRIDOR))
        return tr

    fresh = tracker()
    assert fresh.relocalise(scan, exps, prior)
    assert abs(fresh.pose(exps)[0] - prior[0]) < 1.0  # no track: the tie nearest the prior

    tr = tracker()
    k = int(np.argmin(np.hypot(exps[:, 0] - true[0], exps[:, 1] - true[1]) + 10 * (exps[:, 2] != 0)))
    tr.seed(k, relative(exps[k], true + np.array([0.0, 0.15, 0.03])))  # right place, a little off
    assert tr.relocalise(scan, exps, prior)
    est = tr.pose(exps)
    assert abs(est[0] - true[0]) < 0.3 and abs(est[1] - true[1]) < 0.05 and abs(est[2] - true[2]) < 0.02, est
    assert tr.relocalisations == 1 and tr.valid


def test_plane_icp_recovers_an_offset_and_keeps_a_corridors_free_direction():
    """From 0.1 m and 1 degree off, point-to-plane steps land on the true pose in the room; in
    a corridor they correct the offset across it and leave the one along it where it was."""
    true = np.array([4.0, 3.0, 0.3])
    world, tree = _world_cloud(true)
    live = scan_points(cast(true), ANGLES, FORWARD, 8.0)
    out = plane_icp(live, tree, world, cloud_normals(world, tree), true + (0.08, -0.06, math.radians(1.0)), 10, 0.3)
    assert math.hypot(*(out[:2] - true[:2])) < 0.01 and abs(out[2] - true[2]) < math.radians(0.05)
    pose = np.array([20.0, 1.2, 0.0])
    world, tree = _world_cloud(pose, CORRIDOR)
    live = scan_points(cast(pose, segments=CORRIDOR), ANGLES, FORWARD, 8.0)
    out = plane_icp(live, tree, world, cloud_normals(world, tree), pose + (0.3, 0.1, 0.0), 10, 0.3)
    assert abs(out[1] - 1.2) < 0.01 and abs(out[0] - 20.3) < 0.01 and abs(out[2]) < math.radians(0.05)
    assert np.allclose(plane_icp(np.zeros((0, 2)), tree, world, cloud_normals(world, tree), pose, 10, 0.3), pose)


def _odometry_headings(plane_iterations: int) -> np.ndarray:
    """Scan-to-map odometry (track_step) from the true pose every 0.2 m along the room, against
    scans (1 cm range noise) kept every 0.5 m at their true poses: the fixes' headings (deg)."""
    rng = np.random.default_rng(3)
    tr = ScanTracker(ANGLES, ScanTrackerConfig(plane_iterations=plane_iterations))
    poses, headings = [], []
    for i, x in enumerate(np.arange(1.0, 11.0, 0.1)):
        true = np.array([x, 3.6, 0.0])
        scan = cast(true) + rng.normal(0.0, 0.01, len(ANGLES))
        if poses and i % 2 == 0:
            fix, frac = tr.track_step(scan, np.array(poses), true)
            assert frac > 0.6
            headings.append(math.degrees(fix[2]))
        if i % 5 == 0:
            tr.add_reference(len(poses), scan)
            poses.append(true)
    return np.array(headings)


def test_scan_to_map_odometry_is_unbiased_with_point_to_plane_steps():
    """Point-to-point (the default) pairs points with a wall's nearest hits: its fixes turn the
    heading 0.045 degrees a fit on average here (laser odometry adds them up: degrees over a
    tour); eight point-to-plane steps leave 0.005 and a third of the spread."""
    plane, point = _odometry_headings(8), _odometry_headings(ScanTrackerConfig().plane_iterations)
    assert abs(plane.mean()) < 0.015 and plane.std() < 0.08
    assert abs(point.mean()) > 2 * abs(plane.mean()) and point.std() > 2 * plane.std()
    with pytest.raises(TaskError, match="plane_iterations"):
        ScanTrackerConfig(plane_iterations=-1)
