"""The navigator's and drivers' configs refuse bad settings by name, with the value."""

import math

import pytest

from ratslam.errors import ConfigError
from sim.driving import DriverConfig
from tasks.agents.ratslam_navigator import NavigatorConfig
from tasks.driving import LocalMapConfig
from tasks.errors import TaskError


@pytest.mark.parametrize("cls, section, field, value", [
    (NavigatorConfig, "navigator", "timeout_s", 0.0),
    (NavigatorConfig, "navigator", "stall_s", math.nan),
    (NavigatorConfig, "navigator", "block_s", -1.0),
    (NavigatorConfig, "navigator", "inject_energy", 1.5),
    (NavigatorConfig, "navigator", "join_window", 0),
    (NavigatorConfig, "navigator", "links_blamed", 2.5),
    (NavigatorConfig, "navigator", "freeze_tour_map", "yes"),
    (NavigatorConfig, "navigator", "declare_still_steps", 0),
    (NavigatorConfig, "navigator", "still_turn_radps", -0.1),
    (NavigatorConfig, "navigator", "camera", ""),
    (NavigatorConfig, "navigator", "slam_follows_track_m", -0.5),
    (NavigatorConfig, "navigator", "slam_follows_track_m", math.inf),
    (DriverConfig, "driver", "speed", 0.0),
    (DriverConfig, "driver", "lookahead", -1.0),
    (DriverConfig, "driver", "avoid_gain", math.inf),
    (LocalMapConfig, "local_map", "resolution", -0.1),
    (LocalMapConfig, "local_map", "forget_per_s", 1.5),
])
def test_a_bad_setting_is_refused_by_name(cls, section, field, value):
    # the driver is the simulator layer's: its settings raise ConfigError
    with pytest.raises(ConfigError if cls is DriverConfig else TaskError) as e:
        cls(**{field: value})
    assert f"{section}.{field}" in str(e.value) and repr(value).strip("'") in str(e.value)


@pytest.mark.parametrize("cls", [NavigatorConfig, DriverConfig, LocalMapConfig])
def test_the_defaults_and_zero_offs_are_accepted(cls):
    cls()
    if cls is NavigatorConfig:
        NavigatorConfig(block_s=0.0, insist_after_stalls=0, links_blamed=0, tour_closure_margin=0.0,
                        slam_follows_track_m=0.0)
    elif cls is LocalMapConfig:
        LocalMapConfig(detour_m=0.0, clearance_cost=0.0)
