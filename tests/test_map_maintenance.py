"""Map maintenance for lifelong operation: density pruning, link merging, reuse on revisits and
local relaxation, checked in closed form on synthetic maps."""

import math

import numpy as np
import pytest

from ratslam.config import ExperienceMapConfig, load_config
from ratslam.errors import ConfigError, InputError
from ratslam.experience_map import ExperienceMap, _within_budget
from ratslam.map_maintenance import density_survivors
from ratslam.planning import Planner

CELL = 0.25
SHAPE = (400, 400, 36)


def drive_loop(em: ExperienceMap, laps: int, rng: np.random.Generator, side_m: float = 8.0, step_m: float = 0.2,
               speed: float = 0.4, p_new_view: float = 0.3, place_m: float = 0.4, next_template: list | None = None,
               record: list | None = None) -> None:
    """Drive a square loop ``laps`` times with exact odometry: the pose-cell peak is the true pose
    in cells; each place (every ``place_m`` along the loop) has its own template, but a frame
    shows a never-seen template with probability ``p_new_view`` (a view the local view did not
    recognise). ``record`` gets the experience count after every lap."""
    per_side = int(round(side_m / step_m))
    n_steps = 4 * per_side
    period = 4 * side_m
    fresh = next_template if next_template is not None else [10_000]
    x, y, th = 10.0, 10.0, 0.0
    t = 0.0
    dt = step_m / speed
    for _ in range(laps):
        for k in range(n_steps):
            s = (k * step_m) % period
            if rng.random() < p_new_view:
                template = fresh[0]
                fresh[0] += 1
            else:
                template = int(s / place_m)
            cell = (x / CELL, y / CELL, (th % (2 * math.pi)) / (2 * math.pi) * SHAPE[2])
            em.update(cell, template, t)
            em.integrate(speed, 0.0, dt)
            x += step_m * math.cos(th)
            y += step_m * math.sin(th)
            t += dt
            if (k + 1) % per_side == 0:
                em.integrate(0.0, math.pi / 2, 1.0)
                th += math.pi / 2
                t += 1.0
        if record is not None:
            record.append(em.n_experiences)


def chain_map(points: np.ndarray, speed: float = 0.5) -> ExperienceMap:
    """Experiences at ``points`` (N, 2) driven in order at ``speed`` (a new template each)."""
    em = ExperienceMap(ExperienceMapConfig(relax_iterations=0), SHAPE, CELL)
    t = 0.0
    for i, p in enumerate(points):
        if i:
            step = p - points[i - 1]
            dist = float(np.hypot(*step))
            heading = math.atan2(step[1], step[0])
            turn = float((heading - em.robot_pose()[2] + math.pi) % (2 * math.pi) - math.pi)
            if abs(turn) > 1e-12:           # turn on the spot for a second at a corner
                em.integrate(0.0, turn, 1.0)
                t += 1.0
            em.integrate(speed, 0.0, dist / speed)
            t += dist / speed
        em.update((p[0] / CELL, p[1] / CELL, 0.0), i, t)
    return em


def test_survivors_are_a_radius_apart_and_each_merged_one_is_within_the_radius_of_its_survivor():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 10, size=(400, 2))
    owner = density_survivors(xy, 1.0)
    surv = np.flatnonzero(owner == np.arange(400))
    d = np.hypot(*(xy[surv, None, :] - xy[None, surv, :]).transpose(2, 0, 1))
    assert np.all(d[np.triu_indices(surv.size, 1)] >= 1.0)
    assert np.all(owner[surv] == surv)
    assert np.all(np.hypot(*(xy - xy[owner]).T) < 1.0)
    assert np.all(owner <= np.arange(400))                   # oldest first: a survivor is never younger
    # frozen experiences all survive, even closer than the radius
    owner_f = density_survivors(xy, 1.0, keep=50)
    assert np.all(owner_f[:50] == np.arange(50))
    # along a line every 0.3 m: survivors at 0, 1.2, 2.4, ... (4 of every 4 merged into the first)
    line = np.column_stack([np.arange(20) * 0.3, np.zeros(20)])
    assert np.flatnonzero(density_survivors(line, 1.0) == np.arange(20)).tolist() == [0, 4, 8, 12, 16]
    with pytest.raises(InputError):
        density_survivors(xy, 0.0)


def _square_loop_points(side: float = 6.0, step: float = 0.3) -> np.ndarray:
    n = int(round(side / step))
    corners = np.array([[0, 0], [side, 0], [side, side], [0, side], [0, 0]], dtype=float)
    pts = [corners[i] + (corners[i + 1] - corners[i]) * k / n for i in range(4) for k in range(n)]
    return np.array(pts)


def test_a_route_planned_before_and_after_pruning_visits_the_same_surviving_places_at_the_same_time():
    pts = _square_loop_points()
    em = chain_map(pts)
    last = len(pts) - 1
    em._move_to(last)                       # close the loop: the last experience back to the first
    em.integrate(0.5, 0.0, 0.6)
    em.update((pts[0, 0] / CELL, pts[0, 1] / CELL, 0.0), 0, 100.0)
    assert em.find_link(last, 0) >= 0
    planner = Planner(em)
    start, goal = 2, 45                     # two thirds of the way round: the route goes backwards
    before = planner.route(goal, start)
    assert before is not None
    speed, radius = 0.5, 1.0
    res = em.prune(radius)
    assert res.removed > 0 and em.n_experiences == len(pts) - res.removed
    after = Planner(em).route(int(res.survivor[goal]), int(res.survivor[start]))
    mapped = res.survivor[before.experiences]
    mapped = mapped[np.r_[True, mapped[1:] != mapped[:-1]]]
    assert after.experiences.tolist() == mapped.tolist()
    # the time is kept, less the time between the route's ends and their survivors (< radius / speed each)
    assert before.travel_time - 2 * radius / speed - 1e-9 <= after.travel_time <= before.travel_time + 1e-9
    assert abs(after.travel_time - before.travel_time) < 2 * radius / speed


def test_pruning_loses_no_link_between_two_survivors_and_keeps_the_robot_where_it_was():
    rng = np.random.default_rng(3)
    em = ExperienceMap(ExperienceMapConfig(), SHAPE, CELL)
    drive_loop(em, 3, rng, p_new_view=0.3)
    em.integrate(0.3, 0.1, 0.5)
    robot = em.robot_pose()
    poses = em.poses.copy()
    old = em.links()
    res = em.prune(0.8)
    surv, both = res.survivor, res.kept
    assert np.array_equal(surv[both], np.arange(both.size))
    for k in np.flatnonzero(np.isin(old["src"], both) & np.isin(old["dst"], both)):
        j = em.find_link(int(surv[old["src"][k]]), int(surv[old["dst"][k]]))
        assert j >= 0, k
        same_way = em._link["src"][j] == surv[old["src"][k]]
        if same_way:                                        # kept as it was
            for col in ("d", "heading", "facing"):
                assert em._link[col][j] == old[col][k]
    # survivors keep their poses; the robot keeps its map pose
    assert np.array_equal(em.poses, poses[both])
    assert np.allclose(em.robot_pose(), robot, atol=1e-9)
    # every link of the pruned map is consistent with the map (it was composed from it)
    pos_err, head_err = em.link_errors()
    assert pos_err.max() < 0.05 and head_err.max() < 0.05
    # survivors are pairwise a radius apart: at most one per radius
    xy = em.poses[:, :2]
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    assert np.all(d[np.triu_indices(len(xy), 1)] >= 0.8)
    # templates only pruned experiences held are retired
    assert set(res.retired_templates.tolist()).isdisjoint(set(em.templates.tolist()))
    assert len(res.retired_templates) > 0


def test_pruning_keeps_every_pair_of_places_connected():
    rng = np.random.default_rng(4)
    em = ExperienceMap(ExperienceMapConfig(), SHAPE, CELL)
    drive_loop(em, 2, rng, p_new_view=0.5)
    res = em.prune(1.0)
    times = Planner(em).temporal_map(0)
    assert np.all(np.isfinite(times)), "a survivor became unreachable"
    assert res.links_after <= res.links_before


def test_with_a_density_radius_fifty_laps_of_one_loop_keep_the_map_bounded():
    """Without pruning every unrecognised view on every lap makes an experience (the map grows
    with the run); with prune_radius_m the robot re-enters the experiences it made."""
    grow, bounded = [], []
    for radius, laps, record in ((0.0, 10, grow), (0.5, 50, bounded)):
        em = ExperienceMap(ExperienceMapConfig(prune_radius_m=radius), SHAPE, CELL)
        drive_loop(em, laps, np.random.default_rng(7), record=record)
    perimeter = 4 * 8.0
    assert np.all(np.diff(grow) > 30) and grow[-1] > 4 * grow[0]   # the unpruned map grows every lap
    assert bounded[-1] <= 2 * perimeter / 0.5                    # at most ~one per radius along the loop
    assert bounded[-1] - bounded[4] <= 2, bounded                # and it stopped growing after a few laps


def test_density_radius_reuses_experiences_and_keeps_loop_closure_and_planning_working():
    em = ExperienceMap(ExperienceMapConfig(prune_radius_m=0.5), SHAPE, CELL)
    drive_loop(em, 5, np.random.default_rng(9))
    assert em._alias.n > 0                                       # views seen while staying became its views
    assert em.n_experiences <= 2 * 4 * 8.0 / 0.5
    # a further view re-activates its experience: the same view at the same cell
    row = 0
    t, e_id, cell = int(em._alias["template"][row]), int(em._alias["exp"][row]), em._alias["cell"][row]
    ids, act = em.activation(tuple(cell), t)
    assert e_id in ids[act > 0].tolist()
    times = Planner(em).temporal_map(0)
    assert np.all(np.isfinite(times))
    pos_err, _ = em.link_errors()
    assert pos_err.max() < 0.05                                  # exact odometry: a consistent map


def _closure_map(n: int) -> ExperienceMap:
    """A long chain with a loop closure whose link disagrees with the odometry by 0.4 m."""
    em = ExperienceMap(ExperienceMapConfig(relax_iterations=0, solve_on_closure=False), (2000, 2000, 36), CELL)
    for i in range(n):
        if i:
            em.integrate(0.5, 0.0, 1.0)
        em.update((i * 2.0, 0.0, 0.0), i, float(i))
    return em


def test_local_relaxation_matches_the_all_links_relaxation_and_leaves_far_experiences_alone():
    results = {}
    for local in (False, True):
        em = _closure_map(600)
        em.config = ExperienceMapConfig(relax_iterations=0, solve_on_closure=False, relax_local=local)
        # a closure from the last experience back to one 20 places before, 0.4 m off the odometry
        em.integrate(-0.5 * 19.6, 0.0, 1.0)
        em.update((580 * 2.0, 0.0, 0.0), 580, 700.0)
        sweeps = 0
        while em._converged_version != em.version and sweeps < 5000:
            sweeps += em.relax(50) or 1
        results[local] = (em.poses.copy(), sweeps)
    full, local = results[False][0], results[True][0]
    assert np.max(np.abs(full - local)) < 0.02          # equal within 0.02 m (tolerance 1e-4 per sweep)
    moved = np.abs(local[:, 0] - np.arange(600) * 0.5) > 0
    assert not moved[:500].any()                        # the change never reached far experiences
    assert moved[580:].any()


def test_local_relaxation_costs_nothing_when_a_chain_grows_consistently():
    em = ExperienceMap(ExperienceMapConfig(relax_local=True), SHAPE, CELL)
    for i in range(300):
        em.integrate(0.5, 0.0, 1.0)
        em.update((i * 2.0 % 400, 0.0, 0.0), i, float(i))
    assert em.last_relax_iterations == 0 and em._converged_version == em.version


def test_prune_radius_and_relax_local_are_checked_and_off_by_default():
    c = ExperienceMapConfig()
    assert c.prune_radius_m == 0.0 and c.relax_local is False
    with pytest.raises(ConfigError):
        ExperienceMapConfig(prune_radius_m=-1.0)
    with pytest.raises(ConfigError):
        load_config("indoor", overrides={"experience_map": {"relax_local": 1}})
    lifelong = load_config("lifelong")
    assert lifelong.experience_map.prune_radius_m > 0 and lifelong.experience_map.relax_local
    with pytest.raises(InputError):
        ExperienceMap().prune()                           # no radius given and none configured


def test_the_system_prunes_its_map_and_its_frames_keep_their_map_poses():
    from ratslam.config import RatSLAMConfig
    from ratslam.system import RatSLAM

    system = RatSLAM(RatSLAMConfig())
    rng = np.random.default_rng(11)
    for i in range(400):
        system.on_odometry(0.4, 0.3 * math.sin(i / 30.0), 0.1)
        system.on_view(int(rng.integers(0, 40)) if i > 200 else i, t=0.1 * i)
    before = system.frame_map_poses()
    n = system.n_experiences
    res = system.prune_map(0.6)
    assert system.n_experiences == n - res.removed < n
    assert np.allclose(system.frame_map_poses(), before, atol=1e-9)
    assert max(system.frame_experiences) < system.n_experiences


def test_a_map_with_further_views_saves_loads_and_prunes_with_them():
    em = ExperienceMap(ExperienceMapConfig(prune_radius_m=0.5), SHAPE, CELL)
    drive_loop(em, 2, np.random.default_rng(5))
    copy = ExperienceMap(ExperienceMapConfig(prune_radius_m=0.5), SHAPE, CELL)
    copy.load_state_dict(em.state_dict())
    t, cell = int(em._alias["template"][3]), tuple(em._alias["cell"][3])
    for a, b in zip(em.activation(cell, t), copy.activation(cell, t)):
        assert np.array_equal(a, b)
    res = copy.prune(1.0)
    assert copy._alias["exp"].max() < copy.n_experiences
    assert set(res.retired_templates.tolist()).isdisjoint(copy._alias["template"].tolist())
    bad = dict(em.state_dict(), alias_exp=np.full(em._alias.n, 10**6))
    with pytest.raises(ValueError):
        ExperienceMap(ExperienceMapConfig(prune_radius_m=0.5), SHAPE, CELL).load_state_dict(bad)


def test_skipping_the_sweep_of_a_settled_map_gives_exactly_the_all_links_relaxation():
    """The default path's shortcut (no sweep when the experiences new links touch are settled)
    must not change the map: the same drive with the shortcut disabled gives the same poses."""
    maps = []
    for shortcut in (True, False):
        em = ExperienceMap(ExperienceMapConfig(), SHAPE, CELL)
        if not shortcut:
            em._settled = lambda: False
        rng = np.random.default_rng(21)
        drive_loop(em, 3, rng, p_new_view=0.4)
        for _ in range(40):                      # loop closures that disagree with the map
            a, b = (int(x) for x in rng.choice(em.n_experiences, 2, replace=False))
            em._move_to(a)
            em.integrate(0.3, rng.normal(0, 0.3), 1.0)
            em.close_loop(b, rng.normal(0, 0.2, 3), 1e4)
            em.update(tuple(em.cells[em.current]), int(em.templates[em.current]), 1e4)
        maps.append((em.poses.copy(), em.links()))
    assert np.array_equal(maps[0][0], maps[1][0])
    for k in maps[0][1]:
        assert np.array_equal(maps[0][1][k], maps[1][1][k])


def _circle_with_novel_views(max_views: int, frames: int = 2400, p_novel: float = 0.3):
    """RatSLAM (lifelong preset) driven round a 1-minute circle: 60 places, each with its own
    image, but a frame shows a never-seen image with probability ``p_novel``."""
    from ratslam.system import RatSLAM

    system = RatSLAM(load_config("lifelong", overrides={"experience_map": {"max_views": max_views},
                                                        "pose_cells": {"dim_x": 40, "dim_y": 40}}))
    rng = np.random.default_rng(3)
    places = (rng.random((60, 48, 64)) * 255).astype(np.uint8)
    for k in range(frames):
        system.on_odometry(0.5, 2 * math.pi / 60, 1.0 / 10)
        image = (rng.random((48, 64)) * 255).astype(np.uint8) if rng.random() < p_novel else places[(k // 10) % 60]
        system.on_image(image, k / 10)
    return system


def test_max_views_bounds_the_templates_by_the_experiences_and_the_loop_still_closes():
    free, capped = _circle_with_novel_views(0), _circle_with_novel_views(2)
    em = capped.experience_map
    views = [em.n_views(e) for e in range(em.n_experiences)]
    assert max(views) <= 2
    assert capped.n_templates <= 2 * capped.n_experiences < free.n_templates / 3   # every novel view was learnt without the cap
    assert capped.frames == free.frames == 2400                                    # a refused view's frame still counts
    assert capped.n_loop_closures > 0 and abs(capped.n_experiences - free.n_experiences) <= 0.2 * free.n_experiences


def test_max_views_is_checked_and_needs_a_density_radius():
    assert ExperienceMapConfig().max_views == 0
    with pytest.raises(ConfigError):
        ExperienceMapConfig(max_views=-1)
    with pytest.raises(ConfigError):
        ExperienceMapConfig(max_views=3)                     # no prune_radius_m
    em = ExperienceMap(ExperienceMapConfig(prune_radius_m=0.5, max_views=1), SHAPE, CELL)
    assert em.accepts_new_view()                             # no experience yet
    em.update((40.0, 40.0, 0.0), 0, 0.0)
    assert not em.accepts_new_view()                         # the robot stands in it, and it has its one view
    em.integrate(0.5, 0.0, 2.0)                              # 1 m on: beyond the radius, a new place
    assert em.accepts_new_view()


def test_a_prune_leaves_each_survivor_at_most_max_views_views():
    """Merged experiences hand their further views to their survivor; with max_views it keeps the
    ones seen last it has room for, and the templates only the others referred to are retired."""
    em = ExperienceMap(ExperienceMapConfig(prune_radius_m=0.3, max_views=3), SHAPE, CELL)
    drive_loop(em, 3, np.random.default_rng(5))
    before = set(em.referenced_templates().tolist())
    res = em.prune(1.0)
    views = [em.n_views(e) for e in range(em.n_experiences)]
    assert max(views) <= 3
    after = set(em.referenced_templates().tolist())
    assert after < before and set(res.retired_templates.tolist()) == before - after


def test_a_prune_keeps_the_further_views_seen_last_not_the_first_made():
    """Of one place's further views, the one the robot still sees outlives a newer one it saw once
    (the place looks like that view again; the other was a passing person or a moved chair)."""
    def two_places(seen_again: bool) -> ExperienceMap:
        em = ExperienceMap(ExperienceMapConfig(prune_radius_m=0.3, max_views=2), SHAPE, CELL)
        em.update((40.0, 40.0, 0.0), 0, 0.0)              # experience 0, own view 0
        em._add_alias(1, 0, (40.0, 40.0, 0.0), 0.0, em.rel, 1.0)
        em.integrate(0.4, 0.0, 1.0)                        # 0.4 m on: beyond the radius, a new place
        em.update((41.6, 40.0, 0.0), 5, 1.0)               # experience 1, own view 5
        em._add_alias(2, 1, (41.6, 40.0, 0.0), 0.0, em.rel, 2.0)
        if seen_again:
            em.note_view(1, 9.0, 1.0, 1.0)                 # view 1 is the frame's match again at t = 9
        return em

    em = two_places(True)
    assert em._alias["seen"].tolist() == [9.0, 2.0]
    em.prune(1.0)                                          # 1 merges into 0, which has room for one further view
    assert em.n_experiences == 1 and em._alias["template"].tolist() == [1]
    em = two_places(False)
    em.prune(1.0)
    assert em._alias["template"].tolist() == [2]           # none seen since: the newest stays, as before


def test_the_template_budget_drops_the_views_seen_longest_ago_and_keeps_every_own_view():
    # closed form: own views {0, 1}; further views of templates 2, 3, 3, 4 seen at 5, 1, 9, 3.
    # Five templates, budget four: the oldest (template 3 at t 1) goes but 3 is still referred to,
    # then template 4 (t 3) goes and the map refers to four
    keep = _within_budget(np.array([0, 1]), np.array([2, 3, 3, 4]), np.array([5.0, 1.0, 9.0, 3.0]), 4)
    assert keep.tolist() == [True, False, True, False]
    assert _within_budget(np.array([0, 1]), np.array([2, 3]), np.array([1.0, 2.0]), 1).tolist() == [False, False]
    assert _within_budget(np.array([0]), np.array([2]), np.array([1.0]), 5).tolist() == [True]

    em = ExperienceMap(ExperienceMapConfig(prune_radius_m=0.3, max_templates=120), SHAPE, CELL)
    drive_loop(em, 3, np.random.default_rng(5))
    seen = dict(zip(em._alias["template"].tolist(), em._alias["seen"].tolist()))
    before = set(em.referenced_templates().tolist())
    assert len(before) > 120
    res = em.prune(0.3)
    after = set(em.referenced_templates().tolist())
    assert len(after) <= 120 and set(em.templates.tolist()) <= after      # every survivor keeps its own view
    assert set(res.retired_templates.tolist()) == before - after
    kept = [seen[t] for t in em._alias["template"].tolist()]
    gone = [seen[t] for t in (before - after) if t in seen and t not in em.templates.tolist()]
    assert kept and gone and min(kept) >= max(gone) - 1e-9                  # the views dropped were the stalest
    copy = ExperienceMap(ExperienceMapConfig(prune_radius_m=0.3, max_templates=120), SHAPE, CELL)
    copy.load_state_dict(em.state_dict())
    assert np.array_equal(copy._alias["seen"], em._alias["seen"])
    old = {k: v for k, v in em.state_dict().items() if k != "alias_seen"}    # saved before the column
    copy.load_state_dict(old)
    assert np.array_equal(copy._alias["seen"], em.experience_times[em._alias["exp"]])


def test_max_templates_is_checked_and_needs_a_density_radius():
    assert ExperienceMapConfig().max_templates == 0
    for bad in (-1, 2.5, True):
        with pytest.raises(ConfigError):
            ExperienceMapConfig(prune_radius_m=0.5, max_templates=bad)
    with pytest.raises(ConfigError):
        ExperienceMapConfig(max_templates=100)                # no prune_radius_m


def test_the_system_holds_its_template_budget_after_a_prune_and_still_closes_the_loop():
    """A circle where a third of the frames are never-seen images: without a budget the map
    refers to every view it kept; with max_templates the prune leaves it no more than the
    budget, the local view retires the rest, and the next lap is still recognised."""
    from ratslam.system import RatSLAM

    system = RatSLAM(load_config("lifelong", overrides={
        "experience_map": {"max_views": 3, "max_templates": 100},
        "pose_cells": {"dim_x": 40, "dim_y": 40}, "system": {"retire_templates": True}}))
    rng = np.random.default_rng(3)
    places = (rng.random((60, 48, 64)) * 255).astype(np.uint8)

    def lap(k0: int) -> None:
        for k in range(k0, k0 + 600):
            system.on_odometry(0.5, 2 * math.pi / 60, 1.0 / 10)
            image = (rng.random((48, 64)) * 255).astype(np.uint8) if rng.random() < 0.3 else places[(k // 10) % 60]
            system.on_image(image, k / 10)

    lap(0), lap(600)
    assert system.experience_map.referenced_templates().size > 100
    system.prune_map()
    assert system.experience_map.referenced_templates().size <= 100 and system.n_live_templates <= 100
    closures = system.n_loop_closures
    lap(1200)
    assert system.n_loop_closures > closures       # the kept views (every place's own) still close the loop
