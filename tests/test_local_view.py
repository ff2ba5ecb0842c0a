"""Local view cells: closed-form checks on synthetic images (no simulator needed)."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from scipy import ndimage

from ratslam import image_ops
from ratslam.errors import ConfigError, InputError, StateFileError
from ratslam.local_view import LocalViewCells, LocalViewConfig


def textured(rng: np.random.Generator, shape: tuple[int, int], blur: float = 1.5,
             wrap: bool = False) -> np.ndarray:
    """Smooth random texture in [0, 1] (wrapping horizontally for panoramas)."""
    raw = rng.random(shape)
    img = ndimage.gaussian_filter(raw, blur, mode=("nearest", "wrap") if wrap else "nearest")
    return (img - img.min()) / (img.max() - img.min())


def noisy(rng: np.random.Generator, img: np.ndarray, sigma: float) -> np.ndarray:
    return np.clip(img + rng.normal(0.0, sigma, img.shape), 0.0, 1.0)


# ---------------------------------------------------------------- image operations

def test_to_gray_converts_dtypes_and_rgb():
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[..., 1] = 255
    assert np.allclose(image_ops.to_gray(rgb), 0.587, atol=1e-6)
    assert np.allclose(image_ops.to_gray(np.full((2, 3), 65535, np.uint16)), 1.0)
    assert image_ops.to_gray(np.full((2, 3, 1), 0.25)).dtype == np.float32


def test_box_downsample_is_exact_area_average():
    rng = np.random.default_rng(0)
    img = rng.random((36, 48)).astype(np.float32)
    small = image_ops.box_downsample(img, 24, 18)
    assert np.allclose(small, img.reshape(18, 2, 24, 2).mean(axis=(1, 3)), atol=1e-6)
    # fractional ratio: a constant stays constant and the mean is preserved
    odd = image_ops.box_downsample(img, 7, 5)
    assert odd.shape == (5, 7)
    assert abs(odd.mean() - img.mean()) < 1e-5
    assert np.allclose(image_ops.box_downsample(np.full((37, 53), 0.3, np.float32), 24, 18), 0.3)


def test_patch_normalise_matches_direct_window_zscore():
    rng = np.random.default_rng(1)
    img = rng.random((9, 11))
    out = image_ops.patch_normalise(img, 2)
    y, x = 4, 5
    window = img[y - 2:y + 3, x - 2:x + 3]
    z = (img[y, x] - window.mean()) / window.std()
    assert out[y, x] == pytest.approx(np.clip((z + 3) / 6, 0, 1), abs=1e-5)
    corner = img[0:3, 0:3]  # clipped window at the border
    z0 = (img[0, 0] - corner.mean()) / corner.std()
    assert out[0, 0] == pytest.approx(np.clip((z0 + 3) / 6, 0, 1), abs=1e-5)
    assert np.all(image_ops.patch_normalise(np.full((6, 6), 0.7), 2) == 0.5)
    # wrapped columns: a rolled panorama gives the rolled normalisation
    wrapped = image_ops.patch_normalise(img, 2, wrap_columns=True)
    assert np.allclose(image_ops.patch_normalise(np.roll(img, 3, axis=1), 2, wrap_columns=True),
                       np.roll(wrapped, 3, axis=1), atol=1e-6)


def test_global_normalise_and_profile():
    img = np.full((4, 6), 0.2)
    assert np.allclose(image_ops.global_normalise(img, 0.4), 0.4)
    prof = image_ops.column_profile(np.tile(np.arange(1.0, 7.0), (3, 1)))
    assert prof.mean() == pytest.approx(1.0) and prof[-1] / prof[0] == pytest.approx(6.0)


# ---------------------------------------------------------------- SAD matcher

def test_sad_picks_right_template_among_noisy_distractors_and_learns_novel_view():
    rng = np.random.default_rng(2)
    scenes = [textured(rng, (54, 72)) for _ in range(300)]
    lv = LocalViewCells(LocalViewConfig(matcher="sad", prefilter_candidates=64))
    for i, scene in enumerate(scenes):
        first = lv.on_image((scene * 255).astype(np.uint8))
        assert first.is_new and first.template_id == i
    for i in (0, 17, 150, 299):
        match = lv.on_image(noisy(rng, scenes[i], 0.05))
        assert not match.is_new and match.template_id == i
        assert match.error < 0.5 * lv.config.sad_threshold
        assert 0.5 < match.activation <= 1.0
        assert abs(match.relative_angle) < 0.02
    novel = lv.on_image(textured(rng, (54, 72)))
    assert novel.is_new and novel.template_id == 300 and novel.error > lv.config.sad_threshold
    assert lv.n_templates == 301


def test_localising_without_learning_never_grows_the_store():
    rng = np.random.default_rng(16)
    scenes = [textured(rng, (36, 48)) for _ in range(5)]
    lv = LocalViewCells(LocalViewConfig())
    assert lv.on_image(scenes[0], learn=False).template_id == -1  # empty store
    for scene in scenes:
        lv.on_image(scene)
    known = lv.on_image(noisy(rng, scenes[3], 0.03), learn=False)
    assert known.template_id == 3 and not known.is_new and known.activation > 0
    unknown = lv.on_image(textured(rng, (36, 48)), learn=False)
    assert unknown.template_id == -1 and unknown.activation == 0.0 and not unknown.is_new
    assert lv.n_templates == 5


def test_sad_shift_gives_relative_angle_with_sign_convention():
    rng = np.random.default_rng(3)
    world = textured(rng, (54, 200))
    cfg = LocalViewConfig(matcher="sad", fov_deg=60.0, shift_max=5)
    lv = LocalViewCells(cfg)
    lv.on_image(world[:, 60:132])  # 72 columns -> 24 template columns, 3 px each
    for move in (-4, -2, -1, 1, 3, 4):
        # camera turned left (counter-clockwise): the scene moves right in the image
        view = world[:, 60 - 3 * move:132 - 3 * move]
        match = lv.on_image(view)
        assert match.template_id == 0 and not match.is_new
        assert match.shift == pytest.approx(move, abs=0.15)
        expected = move * math.radians(60.0) / 24
        assert match.relative_angle == pytest.approx(expected, abs=0.15 * math.radians(60.0) / 24)


def test_sad_activation_follows_inverse_distance_rule():
    rng = np.random.default_rng(4)
    scene = textured(rng, (36, 48))
    cfg = LocalViewConfig(activation_scale=0.04)
    lv = LocalViewCells(cfg)
    lv.on_image(scene)
    exact = lv.on_image(scene)
    assert exact.activation == pytest.approx(1.0) and exact.error == pytest.approx(0.0, abs=1e-6)
    blurred = lv.on_image(noisy(rng, scene, 0.08))
    assert blurred.activation == pytest.approx(0.04 / (0.04 + blurred.error))
    assert blurred.activation < exact.activation


def test_every_template_within_threshold_is_active_strongest_first():
    rng = np.random.default_rng(12)
    scene = textured(rng, (36, 48))
    strict = LocalViewCells(LocalViewConfig(sad_threshold=0.02))
    for img in (scene, textured(rng, (36, 48)), noisy(rng, scene, 0.08)):
        assert strict.on_image(img).is_new  # the noisy copy is too far for the strict threshold
    cfg = LocalViewConfig(sad_threshold=0.2, max_active=8)
    loose = LocalViewCells(cfg)
    loose.load_state_dict(strict.state_dict())
    match = loose.on_image(scene)
    assert match.template_id == 0 and match.active_ids[0] == 0
    assert 2 in match.active_ids  # the noisy copy is within the loose threshold
    assert list(match.active_levels) == sorted(match.active_levels, reverse=True)
    assert match.active_levels[0] == pytest.approx(match.activation) == pytest.approx(1.0)
    view = loose.preprocess(scene)
    for tid, level in zip(match.active_ids, match.active_levels):
        zero_shift_error = float(np.abs(loose.templates[tid] - view)[:, 4:-4].mean())
        assert level >= cfg.activation_scale / (cfg.activation_scale + zero_shift_error) - 1e-6
    capped = LocalViewCells(LocalViewConfig(sad_threshold=0.2, max_active=1))
    capped.load_state_dict(strict.state_dict())
    assert capped.on_image(scene).active_ids == (0,)


def route_views(rng: np.random.Generator, world: np.ndarray, positions: np.ndarray,
                width: int, sigma: float) -> list[np.ndarray]:
    """Camera windows sliding along a wide textured world, with sensor noise and gain changes."""
    views = []
    for x in positions:
        gain = rng.uniform(0.8, 1.2)
        views.append(np.clip(noisy(rng, world[:, x:x + width], sigma) * gain, 0, 1))
    return views


def test_prefilter_never_changes_the_decision_on_a_revisited_route():
    rng = np.random.default_rng(5)
    world = textured(rng, (54, 8000), blur=2.0)
    first = np.arange(0, 7900, 20)  # ~400 places on the first lap
    again = np.clip(first + rng.integers(-4, 5, first.size), 0, 7928)  # second lap, jittered
    laps = route_views(rng, world, first, 72, 0.03) + route_views(rng, world, again[::2], 72, 0.05)
    fast = LocalViewCells(LocalViewConfig(prefilter_candidates=32, sad_threshold=0.1))
    exact = LocalViewCells(LocalViewConfig(prefilter_candidates=0, sad_threshold=0.1))
    pruned = recognised = 0
    for k, view in enumerate(laps):
        a, b = fast.on_image(view), exact.on_image(view)
        assert (a.template_id, a.is_new) == (b.template_id, b.is_new)
        if a.is_new:  # the error is then the nearest among the compared candidates
            assert min(a.error, b.error) > fast.config.sad_threshold
        else:
            assert a.error == pytest.approx(b.error, abs=1e-9)
        pruned += a.n_compared < b.n_compared
        recognised += k >= first.size and not a.is_new
    assert pruned >= len(laps) - 40  # the prefilter was in use once 32 templates existed
    assert recognised > 0.9 * (len(laps) - first.size)  # the second lap is mostly recognised
    assert fast.n_templates == exact.n_templates


def test_error_bounds_skip_far_templates_without_changing_any_output(monkeypatch):
    """Pooled-error lower bounds skip the exact SAD of far templates: every ViewMatch field
    equals the one of exact matching of all candidates, bit for bit."""
    import ratslam.local_view as lvmod

    rng = np.random.default_rng(8)
    world = textured(rng, (54, 6000), blur=2.0)
    first = np.arange(0, 5900, 20)
    again = np.clip(first + rng.integers(-4, 5, first.size), 0, 5928)
    laps = route_views(rng, world, first, 72, 0.03) + route_views(rng, world, again[::3], 72, 0.05)
    cfg = LocalViewConfig(prefilter_candidates=256, sad_threshold=0.1)
    outputs = []
    for exact_first in (10 ** 9, 8):      # 10**9: the bounds are never used
        monkeypatch.setattr(lvmod, "_EXACT_FIRST", exact_first)
        cells = LocalViewCells(cfg)
        outputs.append([cells.on_image(view) for view in laps])
    assert outputs[0] == outputs[1]
    assert sum(not m.is_new for m in outputs[1][first.size:]) > 0.9 * (len(laps) - first.size)


# ---------------------------------------------------------------- FFT panoramic matcher

@pytest.fixture(scope="module")
def panoramas():
    rng = np.random.default_rng(6)
    return [textured(rng, (32, 256), blur=2.0, wrap=True) for _ in range(40)]


def test_fft_recovers_known_rotation_for_many_shifts(panoramas):
    cfg = LocalViewConfig(matcher="fft", template_width=64, template_height=16)
    lv = LocalViewCells(cfg)
    for pano in panoramas:
        lv.on_image(pano)
    pano = panoramas[11]
    per_column = 2 * math.pi / 256  # image columns: 4 per template column
    for roll in (1, 2, 3, 5, 13, 40, 64, 100, 127, 128, -1, -77, 200, 255):
        match = lv.on_image(np.roll(pano, roll, axis=1))
        assert match.template_id == 11 and not match.is_new
        expected = math.remainder(roll * per_column, 2 * math.pi)
        got_error = math.remainder(match.relative_angle - expected, 2 * math.pi)
        assert abs(got_error) < 0.3 * 2 * math.pi / 64, (roll, match)  # 0.3 template column
        assert match.activation == pytest.approx(max(match.score, 0.0))
        assert match.score > lv.config.fft_threshold  # worst at half-column rolls


def test_fft_learns_a_novel_panorama_and_matches_noisy_rotated_ones(panoramas):
    rng = np.random.default_rng(7)
    lv = LocalViewCells(LocalViewConfig(matcher="fft", template_width=64, template_height=16))
    for pano in panoramas[:30]:
        assert lv.on_image(pano).is_new
    for i in (3, 29):
        m = lv.on_image(noisy(rng, np.roll(panoramas[i], 50, axis=1), 0.05))
        assert m.template_id == i and not m.is_new
    novel = lv.on_image(panoramas[35])
    assert novel.is_new and novel.template_id == 30
    assert novel.score < lv.config.fft_threshold


def test_fft_prefilter_gives_the_exhaustive_decision(panoramas):
    rng = np.random.default_rng(17)
    base = dict(matcher="fft", template_width=64, template_height=16)
    fast = LocalViewCells(LocalViewConfig(prefilter_candidates=4, **base))
    exact = LocalViewCells(LocalViewConfig(prefilter_candidates=0, **base))
    stream = list(panoramas[:30]) + [noisy(rng, np.roll(panoramas[i], int(rng.integers(256)), axis=1), 0.05)
                                     for i in rng.integers(0, 40, 40)]
    for pano in stream:
        a, b = fast.on_image(pano), exact.on_image(pano)
        assert (a.template_id, a.is_new) == (b.template_id, b.is_new)
        assert a.relative_angle == pytest.approx(b.relative_angle, abs=1e-9)
    assert fast.n_templates == exact.n_templates > 30


# ---------------------------------------------------------------- scanline matcher

def test_scanline_matches_profiles_with_shift():
    rng = np.random.default_rng(8)
    worlds = [textured(rng, (40, 200), blur=(3.0, 1.5)) for _ in range(50)]
    lv = LocalViewCells(LocalViewConfig(matcher="scanline", template_width=48, shift_max=6))
    for w in worlds:
        assert lv.on_image(w[:, 20:164]).is_new  # 144 columns -> 48 profile columns
    for i, move in ((4, 2), (33, -3)):
        m = lv.on_image(noisy(rng, worlds[i][:, 20 - 3 * move:164 - 3 * move], 0.02))
        assert m.template_id == i and not m.is_new
        assert m.shift == pytest.approx(move, abs=0.25)
    assert lv.on_image(textured(rng, (40, 144), blur=(3.0, 1.5))).is_new


def test_a_featureless_view_is_neither_matched_nor_learnt():
    """Open grass under the sky (each column the same) matches every other such view: with
    ``min_contrast`` it gives no template at all, and a view with structure is learnt as before;
    a RatSLAM fed it counts the frame and injects nothing."""
    from ratslam.config import load_config
    from ratslam.system import RatSLAM

    rng = np.random.default_rng(9)
    flat = np.vstack([np.full((20, 144), 0.8), np.full((20, 144), 0.35)]) + rng.normal(0, 0.001, (40, 144))
    cfg = LocalViewConfig(matcher="scanline", template_width=48, shift_max=6, min_contrast=0.02)
    lv = LocalViewCells(cfg)
    assert lv.featureless(lv.preprocess(flat))
    for _ in range(3):
        m = lv.on_image(flat)
        assert m.template_id == -1 and m.activation == 0.0 and not m.is_new
    assert lv.n_templates == 0
    world = textured(rng, (40, 144), blur=(3.0, 1.5))
    assert not lv.featureless(lv.preprocess(world)) and lv.on_image(world).is_new and lv.n_templates == 1
    # off (the default): the flat view is a template like any other
    assert LocalViewCells(LocalViewConfig(matcher="scanline", template_width=48, shift_max=6)).on_image(flat).is_new
    system = RatSLAM(load_config("suburb"))
    for k in range(3):
        system.on_image(np.clip(np.vstack([np.full((24, 64), 200.0), np.full((24, 64), 90.0)]), 0, 255).astype(np.uint8),
                        0.1 * k)
    assert system.frames == 3 and system.n_templates == 0


# ---------------------------------------------------------------- state and errors

@pytest.mark.parametrize("matcher", ["sad", "fft", "scanline"])
def test_state_round_trip_gives_identical_outputs(matcher):
    rng = np.random.default_rng(9)
    cfg = LocalViewConfig(matcher=matcher, template_width=32, template_height=12,
                          prefilter_candidates=8, initial_capacity=4)
    wrap = matcher == "fft"
    places = [textured(rng, (36, 96), wrap=wrap) for _ in range(30)]
    stream = [noisy(rng, places[i % 30], 0.04) for i in rng.integers(0, 30, 80)]
    whole = LocalViewCells(cfg)
    expected = [whole.on_image(img) for img in stream]
    first = LocalViewCells(cfg)
    for img in stream[:40]:
        first.on_image(img)
    buffer = io.BytesIO()
    np.savez(buffer, **first.state_dict())
    buffer.seek(0)
    loaded = dict(np.load(buffer, allow_pickle=False))
    resumed = LocalViewCells(cfg)
    resumed.load_state_dict(loaded)
    assert resumed.n_templates == first.n_templates
    assert [resumed.on_image(img) for img in stream[40:]] == expected[40:]


def test_bad_state_is_a_state_file_error():
    lv = LocalViewCells(LocalViewConfig())
    lv.on_image(np.zeros((18, 24)))
    state = lv.state_dict()
    with pytest.raises(StateFileError, match="version"):
        LocalViewCells(LocalViewConfig()).load_state_dict({**state, "version": np.int64(99)})
    with pytest.raises(StateFileError, match="matcher"):
        LocalViewCells(LocalViewConfig(matcher="scanline")).load_state_dict(state)
    with pytest.raises(StateFileError, match="templates"):
        LocalViewCells(LocalViewConfig(template_width=30)).load_state_dict(state)
    with pytest.raises(StateFileError, match="missing"):
        LocalViewCells(LocalViewConfig()).load_state_dict({"version": np.int64(1)})


@pytest.mark.parametrize("image, field", [
    (np.full((18, 24), np.nan), "image"),
    (np.zeros((18, 24, 2)), "image.shape"),
    (np.zeros((2, 18, 24, 3)), "image.shape"),
    (np.zeros((18, 24), np.int64), "image.dtype"),
    (np.full((18, 24), 200.0), "image.range"),  # 8-bit values as float
    (np.zeros((10, 12), np.uint8), "image.shape"),  # smaller than the 24x18 template
    ([[0.0, 1.0]], "image.type"),
])
def test_bad_images_raise_input_error(image, field):
    lv = LocalViewCells(LocalViewConfig())
    with pytest.raises(InputError) as err:
        lv.on_image(image)
    assert err.value.field == field


@pytest.mark.parametrize("kwargs, field", [
    ({"matcher": "orb"}, "matcher"),
    ({"template_width": 0}, "template_width"),
    ({"template_height": 2.5}, "template_height"),
    ({"shift_max": 12}, "shift_max"),
    ({"shift_step": 0}, "shift_step"),
    ({"crop": (0.5, 0.2, 0.0, 1.0)}, "crop"),
    ({"crop": (0.0, 1.0)}, "crop"),
    ({"matcher": "fft", "crop": (0.1, 0.9, 0.0, 1.0)}, "crop"),
    ({"sad_threshold": -0.1}, "sad_threshold"),
    ({"fft_threshold": 1.5}, "fft_threshold"),
    ({"fov_deg": float("nan")}, "fov_deg"),
    ({"patch_radius": True}, "patch_radius"),
    ({"panoramic": "yes"}, "panoramic"),
    ({"prefilter_pool": 17}, "prefilter_pool"),
    ({"fft_prefilter_frequencies": -1}, "fft_prefilter_frequencies"),  # 24 - 2 * 4 = 16 compared columns
    ({"min_contrast": -0.1, "matcher": "scanline"}, "min_contrast"),
    ({"min_contrast": 0.02}, "min_contrast"),     # the sad matcher's patch-normalised view has no such contrast
])
def test_bad_config_raises_config_error(kwargs, field):
    with pytest.raises(ConfigError) as err:
        LocalViewConfig(**kwargs)
    assert err.value.field == field


# ---------------------------------------------------------------- rendered office (ground truth)

@pytest.fixture(scope="module")
def office():
    """The simulator in office_small with a forward camera and a panorama, no moving people."""
    pytest.importorskip("mujoco")
    from sim.config import CameraConfig, PanoramaConfig, SensorsConfig, SimConfig
    from sim.simulator import Simulator
    from sim.world import tour_route

    cfg = SimConfig(sensors=SensorsConfig(forward=CameraConfig(), panorama=PanoramaConfig(), laser=None),
                    people=False, door_schedule=False)
    sim = Simulator("office_small", cfg, seed=0)
    points = np.asarray(tour_route(sim.plan).points, float)
    yield sim, points
    sim.close()


def route_poses(points: np.ndarray, spacing: float) -> np.ndarray:
    """(x, y, heading) every ``spacing`` metres along a polyline."""
    seg = np.diff(points, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.r_[0.0, np.cumsum(length)]
    s = np.arange(0.0, cum[-1], spacing)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    return np.c_[np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1]),
                 np.arctan2(seg[k, 1], seg[k, 0])]


def test_fft_recovers_the_robots_rotation_in_rendered_panoramas(office):
    sim, points = office
    poses = route_poses(points, 1.5)[:24]
    lv = LocalViewCells(LocalViewConfig(matcher="fft", template_width=64, template_height=16, fov_deg=360.0))
    owner = {}
    for i, (x, y, th) in enumerate(poses):
        match = lv.on_image(sim.set_pose(x, y, th).images["panorama"])
        owner.setdefault(match.template_id, i)
    assert len(owner) >= 0.8 * len(poses)  # places 1.5 m apart look different
    rng = np.random.default_rng(13)
    # rank-only copy (never learns) to check place and angle for every query
    ranking = LocalViewCells(LocalViewConfig(matcher="fft", template_width=64, template_height=16,
                                             fov_deg=360.0, fft_threshold=-1.0))
    ranking.load_state_dict(lv.state_dict())
    errors, recognised = [], 0
    for i in rng.choice(len(poses), 10, replace=False):
        x, y, th = poses[i]
        turn = rng.uniform(-math.pi, math.pi)
        image = sim.set_pose(x, y, th + turn).images["panorama"]
        recognised += not lv.on_image(image).is_new
        match = ranking.on_image(image)
        template_pose = poses[owner[match.template_id]]
        assert math.hypot(template_pose[0] - x, template_pose[1] - y) < 1.0
        # relative angle = current heading - the template's heading
        errors.append(abs(math.remainder(match.relative_angle - (th + turn - template_pose[2]), 2 * math.pi)))
    assert recognised >= 7
    assert max(errors) < math.radians(4.0), np.degrees(errors)  # a template column is 5.6 degrees


def test_sad_recognises_rendered_places_on_a_second_lap(office):
    sim, points = office
    poses = route_poses(points, 0.5)[:80]
    lv = LocalViewCells(LocalViewConfig(fov_deg=57.8))
    owner = {}
    for i, (x, y, th) in enumerate(poses):
        match = lv.on_image(sim.set_pose(x, y, th).images["forward"])
        if match.is_new:
            owner[match.template_id] = i
    rng = np.random.default_rng(14)
    good = wrong = 0
    for i, (x, y, th) in enumerate(poses):
        jitter = rng.normal(0.0, [0.05, 0.05, math.radians(3.0)])
        match = lv.on_image(sim.set_pose(x + jitter[0], y + jitter[1], th + jitter[2]).images["forward"])
        if match.is_new or match.template_id not in owner:
            continue
        j = owner[match.template_id]
        near = math.hypot(poses[j][0] - x, poses[j][1] - y) < 1.0
        good += near
        wrong += not near
    assert good >= 0.6 * len(poses) and wrong <= 0.1 * len(poses), (good, wrong)


def test_fft_margin_is_the_best_over_the_best_of_other_stretches(panoramas):
    """margin = best m minus the best m among templates more than margin_window templates
    from the best; template 9, a near copy of template 8 (the same stretch), does not count."""
    rng = np.random.default_rng(8)
    stored = panoramas[:9] + [noisy(rng, panoramas[8], 0.03)] + panoramas[9:12]
    view = np.roll(panoramas[8], 32, axis=1)            # 8 template columns
    matches = {}
    for window in (0, 2):
        lv = LocalViewCells(LocalViewConfig(matcher="fft", template_width=64, template_height=16,
                                            margin_window=window, fft_threshold=0.999))
        for pano in stored:
            lv.on_image(pano)
        assert lv.n_templates == len(stored)
        matches[window] = lv.on_image(view, learn=False)
    match = matches[2]
    assert match.template_id == 8
    eng = lv._engine
    spec = eng._spectrum(lv.preprocess(view))
    scores = [np.fft.irfft((np.conj(eng._spectrum(t)) * spec).sum(axis=1), n=64).max() for t in lv.templates]
    assert scores[9] > max(s for k, s in enumerate(scores) if k not in (8, 9))   # the copy is the runner-up
    far = max(s for k, s in enumerate(scores) if abs(k - 8) > 2)
    assert match.margin == pytest.approx(match.score - far, abs=1e-5)
    assert match.margin > match.score - scores[9] + 0.1
    assert math.isnan(matches[0].margin)
    with pytest.raises(ConfigError, match="margin_window"):
        LocalViewConfig(matcher="fft", margin_window=-1)
