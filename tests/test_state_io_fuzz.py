"""Property-based checks (hypothesis) of the files a user hands RatSLAM: saved states and presets.

Whatever the bytes, loading either gives a working object or the project's own error naming
the file (and, for a preset, the field); nothing else escapes, and a failed save leaves no
half-written file behind.
"""

import json
import math

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from ratslam.config import ExperienceMapConfig, load_config  # noqa: E402
from ratslam.errors import ConfigError, StateFileError  # noqa: E402
from ratslam.state_io import load_state, save_state  # noqa: E402
from ratslam.system import RatSLAM  # noqa: E402

FUZZ = settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A small saved state (pose cells, experiences, links)."""
    system = RatSLAM(load_config("indoor", overrides={"pose_cells": {"dim_x": 20, "dim_y": 20, "dim_th": 12}}))
    for i in range(60):
        system.on_odometry(0.3, 0.2, 0.1)
        system.on_view(i % 17, t=0.1 * i)
    path = tmp_path_factory.mktemp("state") / "map.npz"
    save_state(system, path)
    return path


@FUZZ
@given(data=st.data())
def test_a_damaged_state_file_loads_or_raises_state_file_error_naming_it(saved, tmp_path, data):
    raw = bytearray(saved.read_bytes())
    kind = data.draw(st.sampled_from(["truncate", "flip", "splice"]))
    if kind == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif kind == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] ^= data.draw(st.integers(1, 255))
    else:
        i = data.draw(st.integers(0, len(raw)))
        raw[i:i] = data.draw(st.binary(min_size=1, max_size=64))
    path = tmp_path / "damaged.npz"
    path.write_bytes(bytes(raw))
    try:
        system = load_state(path)
    except StateFileError as exc:
        assert str(path) in str(exc)
    else:                                    # a change the archive does not notice: a working system
        system.on_odometry(0.1, 0.0, 0.1)


def test_a_member_claiming_a_zip_version_zipfile_lacks_is_a_state_file_error(saved, tmp_path):
    """The example hypothesis found: one flipped byte in the central directory's "version needed
    to extract" field; zipfile raises NotImplementedError for it, which used to escape."""
    raw = bytearray(saved.read_bytes())
    at = raw.index(b"PK\x01\x02")  # the first central-directory entry; its bytes 6-7: version needed
    raw[at + 6:at + 8] = (109).to_bytes(2, "little")
    path = tmp_path / "version.npz"
    path.write_bytes(bytes(raw))
    with pytest.raises(StateFileError, match="not a RatSLAM state file"):
        load_state(path)


@FUZZ
@given(value=st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                       st.text(max_size=8), st.lists(st.integers(), max_size=3)),
       field=st.sampled_from(["prune_radius_m", "relax_local", "relax_iterations", "correction",
                              "zone_radius_cells", "solve_every_links", "no_such_field"]))
def test_a_preset_value_of_any_kind_is_taken_or_refused_naming_file_and_field(tmp_path, value, field):
    path = tmp_path / "preset.json"
    path.write_text(json.dumps({"experience_map": {field: value}}))
    try:
        cfg = load_config(str(path))
    except ConfigError as exc:
        assert exc.file == str(path) and exc.field == f"experience_map.{field}"
    else:
        got = getattr(cfg.experience_map, field)
        assert isinstance(got, type(getattr(ExperienceMapConfig(), field)))
        if isinstance(got, float):
            assert math.isfinite(got)


@FUZZ
@given(text=st.text(max_size=40))
def test_a_preset_that_is_not_json_raises_config_error_naming_the_file(tmp_path, text):
    path = tmp_path / "preset.json"
    path.write_text(text)
    try:
        load_config(str(path))
    except ConfigError as exc:
        assert exc.file == str(path)


def test_a_save_that_fails_leaves_the_old_file_whole(tmp_path, saved):
    saved = saved.read_bytes()
    path = tmp_path / "map.npz"
    path.write_bytes(saved)
    system = load_state(path)
    system.experience_map._exp._cols["pose"] = object()      # a state that cannot be written
    with pytest.raises(Exception):
        save_state(system, path)
    assert path.read_bytes() == saved
    assert [p.name for p in tmp_path.iterdir()] == ["map.npz"]
    np.testing.assert_array_equal(load_state(path).experience_map.poses, load_state(path).experience_map.poses)
