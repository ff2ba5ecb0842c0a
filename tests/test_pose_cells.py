"""Pose cells against closed-form expectations: stillness, v*dt motion at every heading
across the wrap, rotation in theta, view injection with decay, decoding across the wrap."""

import math

import numpy as np
import pytest

from ratslam.config import PoseCellConfig
from ratslam.pose_cells import PoseCellNetwork, circular_mean


def _settled(config: PoseCellConfig, start, steps: int = 20) -> PoseCellNetwork:
    pc = PoseCellNetwork(config, start=start)
    for _ in range(steps):
        pc.step(0.0, 0.0, 0.1)
    return pc


def _wrapped_delta(a, b, n):
    return (np.asarray(b) - np.asarray(a) + np.asarray(n) / 2) % np.asarray(n) - np.asarray(n) / 2


def test_packet_stays_put_without_input_and_keeps_unit_mass():
    cfg = PoseCellConfig(dim_x=21, dim_y=21, dim_th=36)
    pc = _settled(cfg, (4.0, 17.0, 9.0), steps=100)
    assert np.allclose(pc.best, (4.0, 17.0, 9.0), atol=1e-6)
    assert pc.activity.sum() == pytest.approx(1.0)
    assert pc.activity.min() >= 0.0
    # the packet is compact: far fewer active cells than the network has
    assert 0 < pc.n_active_cells() < 0.1 * pc.activity.size


@pytest.mark.parametrize("heading_cell", [0, 4, 9, 13, 18, 22, 27, 31, 35])
def test_packet_moves_v_dt_along_its_heading_across_the_wrap(heading_cell):
    cfg = PoseCellConfig(dim_x=30, dim_y=30, dim_th=36, cell_size_m=0.25)
    # start next to a corner so that every heading crosses at least one face
    pc = _settled(cfg, (28.0, 1.5, float(heading_cell)))
    start = np.array(pc.best)
    v, dt, steps = 0.3, 0.1, 40                     # 1.2 m = 4.8 cells, 0.12 cells per step
    for _ in range(steps):
        pc.step(v, 0.0, dt)
    moved = _wrapped_delta(start[:2], pc.best[:2], (30, 30)) * cfg.cell_size_m
    heading = heading_cell * cfg.th_size_rad
    expected = v * dt * steps * np.array([math.cos(heading), math.sin(heading)])
    assert np.linalg.norm(moved - expected) < 0.06 * v * dt * steps     # within 6 % of the distance
    assert abs(_wrapped_delta(start[2], pc.best[2], 36)) < 0.05


@pytest.mark.parametrize("speed", [0.5, 3.0])   # 0.2 and 1.2 cells per step
def test_moves_larger_than_a_cell_per_step_are_integrated(speed):
    cfg = PoseCellConfig(dim_x=30, dim_y=30, dim_th=36, cell_size_m=0.25)
    pc = _settled(cfg, (5.0, 20.0, 27.0))          # heading 270 deg: -y
    start = np.array(pc.best)
    for _ in range(10):
        pc.step(speed, 0.0, 0.1)
    moved = _wrapped_delta(start[:2], pc.best[:2], (30, 30)) * 0.25
    expected = np.array([0.0, -speed * 1.0])
    assert np.linalg.norm(moved - expected) < 0.06 * speed


@pytest.mark.parametrize("omega", [0.35, -1.0, 6.0])
def test_rotation_shifts_theta(omega):
    cfg = PoseCellConfig(dim_x=21, dim_y=21, dim_th=36)
    pc = _settled(cfg, (10.0, 10.0, 34.0))
    start = np.array(pc.best)
    dt, steps = 0.1, 10
    for _ in range(steps):
        pc.step(0.0, omega, dt)
    turned = _wrapped_delta(start[2], pc.best[2], 36) * cfg.th_size_rad
    expected = (omega * dt * steps + math.pi) % (2 * math.pi) - math.pi
    assert abs(turned - expected) < 0.06 * abs(omega * dt * steps) + 0.02
    assert np.allclose(pc.best[:2], start[:2], atol=1e-6)   # rotation does not translate


def test_decoding_is_correct_across_the_wrap():
    cfg = PoseCellConfig(dim_x=21, dim_y=21, dim_th=36)
    pc = _settled(cfg, (20.6, 0.3, 35.5))
    x, y, th = pc.best
    assert _wrapped_delta(x, 20.6, 21) == pytest.approx(0.0, abs=0.5)
    assert _wrapped_delta(y, 0.3, 21) == pytest.approx(0.0, abs=0.5)
    assert _wrapped_delta(th, 35.5, 36) == pytest.approx(0.0, abs=0.6)
    # a symmetric packet straddling the wrap decodes onto the boundary, not the middle
    assert circular_mean(np.array([1.0, 1.0]), np.array([0.0, 9.0]), 10) == pytest.approx(9.5)


def _teach_views(pc: PoseCellNetwork, ids) -> None:
    for tid in ids:
        pc.on_view(tid, 1.0)
        pc.step(0.0, 0.0, 0.1)


def test_one_view_does_not_relocalise_but_a_consistent_sequence_does():
    cfg = PoseCellConfig(dim_x=30, dim_y=30, dim_th=36)
    place_a, place_b = (5.0, 5.0, 0.0), (20.0, 22.0, 18.0)
    # learn templates 0..9 at place B, then move the packet to place A
    pc = _settled(cfg, place_b)
    _teach_views(pc, range(10))
    pc.reset(*place_a)
    for _ in range(20):
        pc.step(0.0, 0.0, 0.1)

    one = PoseCellNetwork(cfg)
    one.load_state_dict(pc.state_dict())
    for _ in range(30):                       # one strong view, seen again and again
        one.on_view(3, 1.0)
        one.step(0.0, 0.0, 0.1)
    assert np.allclose(one.best[:2], place_a[:2], atol=0.5)

    seq = PoseCellNetwork(cfg)
    seq.load_state_dict(pc.state_dict())
    for frame in range(30):                   # the sequence of views learnt at place B
        seq.on_view(frame % 10, 1.0)
        seq.step(0.0, 0.0, 0.1)
    assert np.linalg.norm(_wrapped_delta(seq.best[:2], place_b[:2], (30, 30))) < 1.0


def test_repeated_view_decays_and_restores():
    cfg = PoseCellConfig()
    pc = _settled(cfg, (3.0, 3.0, 3.0))
    pc.on_view(0, 1.0)                         # new: learns, injects nothing
    energies = [pc.on_view(0, 1.0) for _ in range(4)]
    assert energies[0] > 0.0 and energies[0] > energies[1] and energies[-1] == 0.0
    for _ in range(100):                       # other views restore template 0's decay
        pc.on_view(1, 1.0)
    assert pc.on_view(0, 1.0) == pytest.approx(energies[0])


def test_view_injection_is_shifted_by_the_relative_angle():
    cfg = PoseCellConfig(dim_x=21, dim_y=21, dim_th=36)
    pc = _settled(cfg, (10.0, 10.0, 0.0))
    pc.on_view(0, 1.0)
    pc.reset(3.0, 3.0, 0.0)
    before = pc.activity.copy()
    pc.on_view(0, 1.0, relative_angle=math.radians(90))
    added = pc.activity - before
    i, j, k = np.unravel_index(np.argmax(added), added.shape)
    assert (i, j, k) == (10, 10, 9)


def test_large_network_uses_only_the_active_region():
    cfg = PoseCellConfig(dim_x=200, dim_y=100, dim_th=36)
    pc = _settled(cfg, (199.5, 50.0, 0.0), steps=5)
    for _ in range(30):
        pc.step(0.4, 0.3, 0.1)
    xs, ys, ts = pc.active_region()
    assert xs.size < 30 and ys.size < 30
    assert pc.activity.sum() == pytest.approx(1.0)
    outside = pc.activity.copy()
    outside[np.ix_(xs, ys, ts)] = 0.0
    assert not outside.any()


def test_non_finite_odometry_is_an_input_error():
    from ratslam.errors import InputError

    pc = PoseCellNetwork(PoseCellConfig(dim_x=11, dim_y=11))
    with pytest.raises(InputError):
        pc.step(float("nan"), 0.0, 0.1)


def test_active_region_update_matches_the_whole_network_update():
    cfg = PoseCellConfig(dim_x=30, dim_y=30, dim_th=36)
    sparse = PoseCellNetwork(cfg, start=(29.0, 1.0, 35.0))
    dense = PoseCellNetwork(cfg, start=(29.0, 1.0, 35.0))
    rng = np.random.default_rng(0)
    for i in range(60):
        v, w = rng.uniform(0, 1.5), rng.uniform(-2, 2)
        sparse.step(v, w, 0.1)
        for s in dense._support:      # the whole network as the block: plain circular operations
            s[:] = True
        dense.step(v, w, 0.1)
        if i == 30:
            sparse.on_view(0, 1.0)
            dense.on_view(0, 1.0)
    assert np.abs(sparse.activity - dense.activity).max() < 1e-3 * dense.activity.max()
    assert np.allclose(sparse.best, dense.best, atol=1e-2)


@pytest.mark.parametrize("shift", [(2.5, -1.25), (-0.4, 3.0), (1.0, 0.5, 30.5), (0.0, 0.0, -12.25)])
def test_shift_moves_the_whole_packet_across_the_wrap_keeping_its_mass(shift):
    """PoseCellNetwork.shift (a view-anchored loop closure moving the packet onto the place):
    the decoded pose moves by the shift across the wrap (theta too when a turn is given, as a
    view-anchored re-entry does), mass and sign kept, and the attractor keeps the packet there;
    a zero turn is the plain translation, bit for bit."""
    cfg = PoseCellConfig(dim_x=21, dim_y=21, dim_th=36)
    pc = _settled(cfg, (20.0, 1.0, 9.0))
    before = np.array(pc.best)
    pc.shift(*shift)
    want = (before + np.array([shift[0], shift[1], shift[2] if len(shift) > 2 else 0.0])) % np.array(pc.shape)
    assert np.allclose(_wrapped_delta(pc.best, want, pc.shape), 0.0, atol=1e-9)
    assert np.allclose(_wrapped_delta(pc.decode(), want, pc.shape), 0.0, atol=0.05)
    assert pc.activity.sum() == pytest.approx(1.0) and pc.activity.min() >= 0.0
    for _ in range(20):
        pc.step(0.0, 0.0, 0.1)
    assert np.allclose(_wrapped_delta(pc.best, want, pc.shape), 0.0, atol=0.05)
    a, b = _settled(cfg, (20.0, 1.0, 9.0)), _settled(cfg, (20.0, 1.0, 9.0))
    a.shift(shift[0], shift[1])
    b.shift(shift[0], shift[1], 0.0)
    assert np.array_equal(a.activity, b.activity) and a.best == b.best
