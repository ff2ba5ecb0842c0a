"""Property-based checks (hypothesis) of the parsers that take a user's file: floor plans,
scenario files, recorded logs and TUM trajectories (saved states and presets: test_state_io_fuzz).

Whatever the change to a valid file (a value of another type or range at any place in its
JSON, bytes cut off, flipped or spliced in), loading gives a working object or the project's
own error naming the file; nothing else escapes.
"""

import json
import shutil

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from benchmarks.harness.errors import ScenarioError  # noqa: E402
from benchmarks.harness.scenario import load_scenario  # noqa: E402
from ratslam.errors import RatsimError  # noqa: E402
from sim.errors import FloorPlanError, LogFormatError  # noqa: E402
from sim.floorplan import load_floorplan, resolve_floorplan_path  # noqa: E402

FUZZ = settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])

#: any JSON value a user might put in the wrong place
VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10**9, 10**9),
                   st.floats(allow_nan=False, allow_infinity=False, width=32),
                   st.text(max_size=6), st.lists(st.integers(-3, 3), max_size=3),
                   st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))


def _paths(node, prefix=()):
    """Every place in a JSON tree (dict keys and list indices), the root's children first."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in items:
        yield prefix + (key,)
        yield from _paths(child, prefix + (key,))


def _mutate(tree, data):
    """``tree`` with one value replaced by a drawn one, or one key removed."""
    paths = list(_paths(tree))
    where = data.draw(st.sampled_from(paths))
    parent = tree
    for key in where[:-1]:
        parent = parent[key]
    if isinstance(parent, dict) and data.draw(st.booleans()):
        del parent[where[-1]]
    else:
        parent[where[-1]] = data.draw(VALUES)
    return where


def _damage_bytes(raw: bytes, data) -> bytes:
    raw = bytearray(raw)
    kind = data.draw(st.sampled_from(["truncate", "flip", "splice"]))
    if kind == "truncate":
        return bytes(raw[: data.draw(st.integers(0, max(0, len(raw) - 1)))])
    if kind == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] ^= data.draw(st.integers(1, 255))
        return bytes(raw)
    i = data.draw(st.integers(0, len(raw)))
    raw[i:i] = data.draw(st.binary(min_size=1, max_size=32))
    return bytes(raw)


# ------------------------------------------------------------------------ floor plans

@pytest.fixture(scope="module")
def floor_json():
    return json.loads(resolve_floorplan_path("office_small").read_text())


@FUZZ
@given(data=st.data())
def test_a_floor_plan_with_any_value_changed_loads_or_raises_floor_plan_error(floor_json, tmp_path, data):
    tree = json.loads(json.dumps(floor_json))
    _mutate(tree, data)
    path = tmp_path / "floor.json"
    path.write_text(json.dumps(tree))
    try:
        plan = load_floorplan(path)
    except FloorPlanError as exc:
        assert str(path) in str(exc)
    else:
        assert plan.rooms and plan.name


@FUZZ
@given(data=st.data())
def test_a_damaged_floor_plan_file_loads_or_raises_floor_plan_error(tmp_path, data):
    raw = resolve_floorplan_path("office_small").read_bytes()
    path = tmp_path / "floor.json"
    path.write_bytes(_damage_bytes(raw, data))
    try:
        load_floorplan(path)
    except FloorPlanError as exc:
        assert str(path) in str(exc)


# ---------------------------------------------------------------------- scenario files

@FUZZ
@given(name=st.sampled_from(["office-loop", "office-delivery", "office-rooms", "suburb-loop"]), data=st.data())
def test_a_scenario_with_any_value_changed_loads_or_raises_scenario_error(tmp_path, name, data):
    tree = json.loads(open(f"benchmarks/scenarios/{name}.json").read())
    _mutate(tree, data)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(tree))
    try:
        scenario = load_scenario(path)
        scenario.variant(True)
    except ScenarioError as exc:
        assert str(path) in str(exc)


# ---------------------------------------------------------------------------- logs

@pytest.fixture(scope="module")
def log_dir(tmp_path_factory):
    """A short real recording (forward camera and laser) of office_small."""
    from benchmarks.cli import main

    out = tmp_path_factory.mktemp("logs")
    assert main(["record", "office_small", "--out", str(out), "--duration", "3", "--seed", "0"]) == 0
    (path,) = [p for p in out.iterdir() if p.is_dir()]
    return path


def _read_all(path):
    from sim.logs import LogReader

    reader = LogReader(path)
    return sum(1 for _ in reader)


@FUZZ
@given(data=st.data())
def test_a_log_with_meta_json_changed_reads_or_raises_log_format_error(log_dir, tmp_path, data):
    copy = tmp_path / "log"
    shutil.copytree(log_dir, copy, dirs_exist_ok=True)
    meta = json.loads((copy / "meta.json").read_text())
    _mutate(meta, data)
    (copy / "meta.json").write_text(json.dumps(meta))
    try:
        frames = _read_all(copy)
    except LogFormatError as exc:
        assert str(copy) in str(exc)
    else:
        assert frames >= 0


@FUZZ
@given(data=st.data())
def test_a_log_with_a_damaged_file_raises_log_format_error_naming_it(log_dir, tmp_path, data):
    copy = tmp_path / "log"
    shutil.copytree(log_dir, copy, dirs_exist_ok=True)
    name = data.draw(st.sampled_from(sorted(p.name for p in copy.iterdir())))
    before = (copy / name).read_bytes()
    after = _damage_bytes(before, data)
    (copy / name).write_bytes(after)
    try:
        _read_all(copy)
    except LogFormatError as exc:
        assert str(copy) in str(exc)
    else:
        # only a change meta.json's sizes and checksums cannot see gets through: none of its own
        assert name == "meta.json" or after == before


# ------------------------------------------------------------------- TUM trajectories

@FUZZ
@given(lines=st.lists(st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=9).map(
        lambda xs: " ".join(repr(x) for x in xs)),
    st.text(max_size=20)), min_size=0, max_size=6))
def test_a_tum_file_of_any_lines_reads_or_raises_the_projects_error(tmp_path, lines):
    from ratslam.tum import read_tum

    path = tmp_path / "traj.tum"
    path.write_text("\n".join(lines))
    try:
        t, xyz, quat = read_tum(path)
    except RatsimError as exc:
        assert str(path) in str(exc)
    else:
        assert len(t) == len(xyz) == len(quat) and np.all(np.isfinite(t))
