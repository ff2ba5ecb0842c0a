"""The guided tour's door passes (tasks.delivery.tour_doors_order, TourPlan): closed-form
checks on the guide's planned legs, and the guide's commands driven kinematically (no
simulation) to check what it names and which passes it drives or leaves out."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from benchmarks.kinds.delivery import DELIVERY_PLACES
from sim.routes import densify
from tasks.delivery import (DeliveryConfig, DeliveryTask, DoorPass, TourPlan, door_crossings, tour_door_passes, tour_doors,
                            tour_doors_order, tour_legs, tour_order)

# office_large's rooms with two or more doors that hold a place of the experiment (the door
# between office_3 and lab_2 stays shut there): cubicles_1 and lab_1
MULTI_DOOR = ("door_cub1_west", "door_cub1_east", "door_lab1_south", "door_lab1_east", "door_cub1_lab1")


@pytest.fixture(scope="module")
def task():
    """The experiment's floor and places; every door keeps its start state (no schedules)."""
    from sim.floorplan import load_floorplan

    plan = load_floorplan("office_large")
    states = tuple((d.id, (), d.open) for d in plan.doors)
    return DeliveryTask(DeliveryConfig(places=("charger",) + DELIVERY_PLACES, sensors=("laser",), door_schedules=states))


@pytest.fixture(scope="module")
def doors_tour(task):
    return tour_doors_order(task, "charger", True)


def test_the_doors_tour_drives_every_door_of_every_multi_door_room_both_ways(task, doors_tour):
    assert tour_doors(task) == MULTI_DOOR
    places = [s for s in doors_tour if isinstance(s, str)]
    assert places[0] == places[-1] == "charger" and sorted(set(places)) == sorted(task.place_names)
    paths = tour_legs(task, doors_tour)
    driven = np.vstack([densify(p, 0.05) for p in paths])
    for d in MULTI_DOOR:
        door = task.plan.door(d)
        ways = np.concatenate([door_crossings(p, door) for p in paths])
        assert {1, -1} <= set(ways.tolist()), (d, ways)
        assert float(np.hypot(*(driven - door.center).T).min()) < 0.5, d
    # the nearest-first tour never drives two of them (a door shut on the one mapped way into
    # cubicles_1 or lab_1 left no known way round)
    nearest = tour_legs(task, tour_order(task, "charger", True))
    for d in ("door_cub1_east", "door_lab1_south"):
        assert not any(len(door_crossings(p, task.plan.door(d))) for p in nearest), d


def test_door_loops_leave_a_place_and_come_back_to_it_another_way(task, doors_tour):
    """Each pass runs 1 m before its door to 1 m beyond, between two visits of one place; the
    legs out to it and back do not cross its door; the nearest-first tour's legs all remain."""
    passes = [i for i, s in enumerate(doors_tour) if isinstance(s, DoorPass)]
    assert sorted(doors_tour[i].door for i in passes) == ["door_cub1_east"] * 2 + ["door_lab1_south"] * 2
    for i in passes:
        s = doors_tour[i]
        door = task.plan.door(s.door)
        assert math.dist(s.entry, door.center) == pytest.approx(1.0) and math.dist(s.exit, door.center) == pytest.approx(1.0)
        assert len(door_crossings(np.array([s.entry, s.exit]), door)) == 1
        assert isinstance(doors_tour[i - 1], str) and doors_tour[i - 1] == doors_tour[i + 1]
        out, through, back = tour_legs(task, doors_tour[i - 1:i + 2])
        assert not len(door_crossings(out, door)) and not len(door_crossings(back, door))
    # both ways: the same loop reversed
    first = [doors_tour[i] for i in passes if doors_tour[i].door == "door_cub1_east"]
    assert first[1] == first[0].reversed()
    nearest = tour_order(task, "charger", True)
    places = [s for j, s in enumerate(doors_tour) if isinstance(s, str) and not (j > 0 and isinstance(doors_tour[j - 1], DoorPass))]
    assert places[:len(nearest)] == list(nearest)


def test_door_loops_one_way_add_fewer(task):
    """Without ``both_ways`` each door is driven at least once, by fewer passes."""
    once = tour_door_passes(task, tour_order(task, "charger", False), False)
    both = tour_door_passes(task, tour_order(task, "charger", True), True)
    paths = tour_legs(task, once)
    for d in MULTI_DOOR:
        assert any(len(door_crossings(p, task.plan.door(d))) for p in paths), d
    assert 0 < sum(isinstance(s, DoorPass) for s in once) < sum(isinstance(s, DoorPass) for s in both)


@dataclass
class Frame:
    """What the guide reads of a simulator frame (a kinematic robot: no MuJoCo needed here)."""

    x: float
    y: float
    th: float
    t: float
    dt: float = 0.2
    laser = None
    collision = False

    @property
    def pose(self):
        return (self.x, self.y, self.th)


def drive(task, stops, limit_s=3000.0, held=(math.inf, math.inf), commands=None):
    """The guide's commands integrated as a unicycle; the places it names, in order. Over the
    world times ``held`` (start, end) the robot does not move, whatever it is told (wedged);
    ``commands`` collects (t, v, w)."""
    p = task.plan.place(stops[0])
    f = Frame(p.x, p.y, p.theta, 0.0)
    guide = TourPlan(task, stops, f)
    named = []
    while not guide.done and f.t < limit_s:
        v, w = guide.command(f)
        if commands is not None:
            commands.append((f.t, v, w))
        if held[0] <= f.t < held[1]:
            v = w = 0.0
        mid = f.th + 0.5 * w * f.dt
        f = Frame(f.x + v * f.dt * math.cos(mid), f.y + v * f.dt * math.sin(mid), f.th + w * f.dt, f.t + f.dt)
        guide.advance(f)
        if guide.place_here:
            named.append(guide.place_here)
    return guide, named


def test_the_guide_names_only_places_and_drives_every_pass(task, doors_tour):
    guide, named = drive(task, doors_tour)
    assert guide.done
    assert named == [s for s in doors_tour[1:] if isinstance(s, str)]
    assert guide.passed == [s for s in doors_tour if isinstance(s, DoorPass)] and guide.skipped == []
    assert guide.unstuck == 0


def test_a_guide_whose_robot_is_wedged_backs_off_and_plans_the_leg_again(task):
    """Wedged from 20 s to 80 s (it moves not at all): the guide keeps driving for STUCK_S,
    then reverses for BACKOFF_S, and again while the robot stays wedged; free again, it
    finishes the tour and names every place. Never reversed before STUCK_S of no progress."""
    stops = ("charger", "cubicles_1_desk", "lab_1_bench", "charger")
    commands = []
    guide, named = drive(task, stops, held=(20.0, 80.0), commands=commands)
    assert guide.done and named == list(stops[1:])
    back = [t for t, v, w in commands if v < 0]
    assert back and min(back) >= 20.0 + TourPlan.STUCK_S - 0.3
    assert 2 <= guide.unstuck <= math.ceil(60.0 / (TourPlan.STUCK_S + TourPlan.BACKOFF_S))
    assert all(abs(v + TourPlan.BACKOFF_MPS) < 1e-9 and w == 0.0 for t, v, w in commands if v < 0)


def test_the_guide_leaves_out_a_pass_whose_door_is_shut():
    """cub1_east shut for the whole tour (its schedule opens it only after): its passes are
    left out, the others driven, and every place is still named."""
    from sim.floorplan import load_floorplan

    plan = load_floorplan("office_large")
    states = tuple((d.id, (1e6,) if d.id == "door_cub1_east" else (), d.open and d.id != "door_cub1_east")
                   for d in plan.doors)
    shut = DeliveryTask(DeliveryConfig(places=("charger",) + DELIVERY_PLACES, sensors=("laser",), door_schedules=states))
    stops = ("charger", "cubicles_1_desk", DoorPass("door_cub1_east", (14.0, 13.5), (14.0, 11.5)), "cubicles_1_desk",
             "lab_1_bench", DoorPass("door_lab1_south", (26.0, 13.5), (26.0, 11.5)), "lab_1_bench", "charger")
    guide, named = drive(shut, stops)
    assert guide.done and named == ["cubicles_1_desk", "cubicles_1_desk", "lab_1_bench", "lab_1_bench", "charger"]
    assert [d.door for d in guide.skipped] == ["door_cub1_east"] and [d.door for d in guide.passed] == ["door_lab1_south"]
