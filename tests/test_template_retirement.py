"""Retiring view templates no experience refers to (issue 27, map maintenance).

After ``RatSLAM.prune_map`` the local view retires exactly the templates that no surviving
experience or further view refers to: they keep their ids, are never matched again, leave the
matcher's arrays and the memory (only the live ones' pixels are kept and saved, with a mask over
the ids); without a prune nothing changes."""

import dataclasses
import math

import numpy as np
import pytest

from ratslam.config import PoseCellConfig, SystemConfig, load_config
from ratslam.errors import ConfigError, InputError, StateFileError
from ratslam.local_view import LocalViewCells, LocalViewConfig
from ratslam.state_io import load_state, save_state
from ratslam.system import RatSLAM

RADIUS, SPEED, DT, PLACES = 3.0, 0.4, 0.1, 75
TEXTURES = np.random.default_rng(99).integers(0, 255, size=(PLACES, 24, 32)).astype(np.uint8)


def _config(retire: bool = True):
    base = load_config("indoor")
    return dataclasses.replace(base, pose_cells=PoseCellConfig(dim_x=40, dim_y=40),
                               system=dataclasses.replace(base.system, retire_templates=retire))


def circle_run(system: RatSLAM, start: int, frames: int, rng: np.random.Generator) -> list:
    """Drive a 3 m circle whose 75 places each show one texture, odometry 2 % long and biased;
    returns the local view's match of every frame."""
    omega = SPEED / RADIUS
    matches = []
    for i in range(start, start + frames):
        th = omega * i * DT
        system.on_odometry(SPEED * 1.02 + rng.normal(0, 0.01), omega + 0.003 + rng.normal(0, 0.01), DT)
        place = int(th / (2 * math.pi) * PLACES) % PLACES
        matches.append(system.on_image(TEXTURES[place], t=i * DT))
    return matches


LAP = int(2 * math.pi * RADIUS / SPEED / DT)


def _pruned_system(laps: float = 1.5):
    system = RatSLAM(_config())
    circle_run(system, 0, int(laps * LAP), np.random.default_rng(1))
    before = system.n_templates
    result = system.prune_map(0.6)
    return system, result, before


def _referenced(system: RatSLAM) -> set[int]:
    em = system.experience_map
    return set(em.templates.tolist()) | set(em._alias["template"].tolist())


def test_a_prune_retires_exactly_the_templates_no_experience_or_further_view_refers_to():
    system, result, before = _pruned_system()
    lv = system.local_view
    assert system.n_templates == before == PLACES                  # ids stay: nothing renumbered
    expected = set(range(before)) - _referenced(system)
    assert len(expected) >= PLACES // 3                             # 0.6 m merges 2-3 places of 0.25 m
    assert set(np.flatnonzero(lv.retired).tolist()) == expected
    assert set(result.retired_templates.tolist()) == expected
    assert set(lv.live_ids.tolist()) == set(range(before)) - expected
    c = system.counters()
    assert c["templates"] == before and c["templates_retired"] == len(expected)
    assert c["templates_live"] == before - len(expected) == system.n_live_templates
    # the matcher holds the live templates only: its cost follows them
    assert lv._engine.regions.size == lv._engine.pooled.size == lv.n_live_templates
    # every surviving experience's template is still live
    assert not lv.retired[system.experience_map.templates].any()
    # a second prune of the same map retires nothing more
    assert system.prune_map(0.6).retired_templates.size == 0


def test_a_retired_templates_view_is_never_matched_to_it_again():
    system, _, before = _pruned_system()
    lv = system.local_view
    gone = np.flatnonzero(lv.retired)
    for t in gone[:10].tolist():
        m = lv.on_image(TEXTURES[t])                                # the very image it was learnt from
        assert m.template_id != t and t not in m.active_ids
        assert m.is_new and m.template_id >= before                 # nothing else looks like it: a new one
    # a live template's own view still matches it exactly
    keep = int(lv.live_ids[0])
    m = lv.on_image(TEXTURES[keep])
    assert m.template_id == keep and not m.is_new and m.error < 1e-6


@pytest.mark.parametrize("matcher", ["sad", "fft"])
def test_after_retiring_live_templates_match_exactly_as_a_store_of_only_them_would(matcher):
    """The matcher rows are compacted, so ids must be mapped back: a store that learnt all views and
    retired some answers every query as a store that learnt only the others, with their ids."""
    rng = np.random.default_rng(3)
    views = rng.integers(0, 255, size=(60, 24, 48)).astype(np.uint8)
    cfg = LocalViewConfig(matcher=matcher, template_width=24, template_height=12, prefilter_candidates=16,
                          fft_prefilter_frequencies=4)
    full, only = LocalViewCells(cfg), LocalViewCells(cfg)
    for v in views:
        full.on_image(v)
    assert full.n_templates == 60
    retired = np.arange(0, 60, 3)
    assert np.array_equal(full.retire(retired), retired)
    live = np.setdiff1d(np.arange(60), retired)
    for v in views[live]:
        only.on_image(v)
    assert full.n_live_templates == only.n_templates == live.size
    for i in live[::4].tolist():
        query = np.roll(views[i], 2, axis=1)
        a, b = full.on_image(query, learn=False), only.on_image(query, learn=False)
        assert a.template_id == live[b.template_id] == i
        assert (a.error, a.shift, a.activation, a.n_compared) == (b.error, b.shift, b.activation, b.n_compared)
        assert a.active_ids == tuple(int(live[j]) for j in b.active_ids)
        assert a.n_compared <= full.n_live_templates


def test_loop_closure_and_planning_keep_working_after_retirement():
    system, _, _ = _pruned_system()
    lv = system.local_view
    closures, n_exp, before = system.n_loop_closures, system.n_experiences, system.n_templates
    matches = circle_run(system, int(1.5 * LAP), 2 * LAP, np.random.default_rng(2))
    retired = set(np.flatnonzero(lv.retired).tolist())
    assert not retired & {m.template_id for m in matches}              # no retired template was matched
    assert not retired & {t for m in matches for t in m.active_ids}
    assert system.n_templates > before                                 # the retired places learnt new ones
    assert system.n_loop_closures >= closures + 2                      # and the loop still closes
    assert system.n_experiences > n_exp
    route = system.plan_to(0)
    assert route is not None and route.experiences[0] == system.active_experience and route.experiences[-1] == 0
    assert np.all(np.isfinite(system.temporal_map()))                 # every place still reachable
    # the robot's map pose stays on the circle (it closes its loop on the pruned map)
    x, y = system.robot_map_pose[:2]
    assert abs(math.hypot(x, y - RADIUS) - RADIUS) < 1.0


def test_the_saved_state_carries_the_retired_mask_and_resumes_exactly(tmp_path):
    system, _, _ = _pruned_system()
    path = save_state(system, tmp_path / "state.npz")
    loaded = load_state(path)
    assert np.array_equal(loaded.local_view.retired, system.local_view.retired)
    assert np.array_equal(loaded.local_view.live_ids, system.local_view.live_ids)
    assert np.array_equal(loaded.local_view.templates, system.local_view.templates)  # the live ones' pixels
    assert loaded.counters() == system.counters()
    a = circle_run(system, int(1.5 * LAP), 200, np.random.default_rng(5))
    b = circle_run(loaded, int(1.5 * LAP), 200, np.random.default_rng(5))
    assert a == b
    assert np.array_equal(system.experience_map.poses, loaded.experience_map.poses)
    bad = dict(system.local_view.state_dict(), retired=np.zeros(3, dtype=bool))
    with pytest.raises(StateFileError) as err:
        LocalViewCells(system.local_view.config).load_state_dict(bad)
    assert err.value.field == "local_view.retired"


def test_without_a_prune_maps_are_bit_identical_with_retirement_on_or_off():
    runs = []
    for retire in (True, False):
        system = RatSLAM(_config(retire))
        matches = circle_run(system, 0, int(1.3 * LAP), np.random.default_rng(4))
        runs.append((system, matches))
    (a, ma), (b, mb) = runs
    assert ma == mb
    assert np.array_equal(a.experience_map.poses, b.experience_map.poses)
    assert np.array_equal(a.pose_cells.activity, b.pose_cells.activity)
    assert np.array_equal(a.local_view.templates, b.local_view.templates)
    la, lb = a.experience_map.links(), b.experience_map.links()
    assert all(np.array_equal(la[k], lb[k]) for k in la)
    assert "retired" not in a.local_view.state_dict()                # the saved state as before
    assert a.counters() == b.counters() and a.counters()["templates_retired"] == 0
    # with the flag off a prune retires nothing from the local view
    b.prune_map(0.6)
    assert b.local_view.n_retired_templates == 0 and b.n_live_templates == b.n_templates


def test_bad_template_ids_and_flag_values_are_errors_naming_the_field():
    lv = LocalViewCells(LocalViewConfig())
    lv.on_image(TEXTURES[0])
    for bad in ([5], [-1], [0.5], [[0]]):
        with pytest.raises(InputError) as err:
            lv.retire(bad)
        assert err.value.field == "template_ids"
    assert SystemConfig().retire_templates is False                    # today's behaviour by default
    with pytest.raises(ConfigError) as err:
        SystemConfig(retire_templates="yes")
    assert err.value.field == "retire_templates"
    assert lv.retire([]).size == 0 and lv.n_live_templates == 1
    assert np.array_equal(lv.retire([0]), [0]) and lv.n_live_templates == 0
    m = lv.on_image(TEXTURES[0])                                       # every template retired: learn
    assert m.is_new and m.template_id == 1


def test_a_retired_templates_pixels_are_released_and_the_live_ones_keep_their_ids():
    system = RatSLAM(_config())
    circle_run(system, 0, int(1.5 * LAP), np.random.default_rng(1))
    lv = system.local_view
    pixels = lv.templates.copy()                      # row = id: none retired yet
    system.prune_map(0.6)
    live = lv.live_ids
    assert 0 < lv.n_live_templates == live.size == lv.templates.shape[0] < lv.n_templates == pixels.shape[0]
    assert np.array_equal(lv.templates, pixels[live])  # each live template's pixels, in id order
    assert lv.state_dict()["templates"].shape[0] == live.size
    # a state saved before the pixels were dropped (every template's, and the mask) loads the same
    old = dict(lv.state_dict(), templates=pixels)
    again = LocalViewCells(lv.config)
    again.load_state_dict(old)
    assert np.array_equal(again.templates, lv.templates) and np.array_equal(again.live_ids, live)
    assert again.n_templates == lv.n_templates
    view = TEXTURES[3]
    assert again.on_image(view, learn=False) == lv.on_image(view, learn=False)
    with pytest.raises(StateFileError) as err:      # neither every template's pixels nor the live ones'
        LocalViewCells(lv.config).load_state_dict(dict(old, templates=pixels[: live.size + 1]))
    assert err.value.field == "local_view.retired"
