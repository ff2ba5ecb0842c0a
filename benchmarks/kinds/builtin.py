"""The built-in episode kinds, registered with the harness when this module is imported.

The harness loads this module by name (``registry.KIND_PACKAGES``) and never imports the
kinds itself, so imports point one way: kinds -> harness.
"""


from __future__ import annotations

from benchmarks.harness.registry import EpisodeKind, register
from benchmarks.kinds import delivery, delivery_days, episodes, fetch, object_recognition, object_search, suburb

BUILTIN_KINDS = tuple(register(kind) for kind in (
    EpisodeKind(
        name="sim_drive",
        run=episodes.sim_drive,
        description="drive the robot's route in MuJoCo; dead-reckoning drift of its odometry against ground truth",
        requires=("world", "duration_s"),
        params=dict(episodes.SIM_DRIVE_PARAMS),
        plot=episodes.plot_sim_drive,
    ),
    EpisodeKind(
        name="slam_mapping",
        run=episodes.slam_mapping,
        description="record a tour with the simulator, run the RatSLAM stack over the log, score it against ground truth",
        requires=("world", "duration_s", "preset"),
        params=dict(episodes.SLAM_MAPPING_PARAMS),
    ),
    EpisodeKind(
        name="room_labeling",
        run=episodes.room_labeling,
        description="the RatChat protocol: learn room and corridor names on a tour, recognise them on the revisit",
        params=dict(episodes.ROOM_LABELING_PARAMS),
        plot=episodes.plot_room_labeling,
    ),
    EpisodeKind(
        name="delivery",
        run=delivery.delivery_episode,
        description="the paper's delivery experiment: guided tour, then deliveries and dockings by the RatSLAM navigator in a changing office",
        requires=("world",),
        params=dict(delivery.DELIVERY_PARAMS),
        plot=delivery.plot_delivery,
        progress_unit="deliveries",
    ),
    EpisodeKind(
        name="delivery_days",
        run=delivery_days.delivery_days_episode,
        description="days of delivery: a working day a process, the robot's map saved at night and loaded in the morning",
        requires=("world",),
        params=dict(delivery_days.DAYS_PARAMS),
        plot=delivery_days.plot_delivery_days,
        progress_unit="days",
    ),
    EpisodeKind(
        name="object_recognition",
        run=episodes.object_recognition,
        description="active object recognition on rendered pan-tilt-zoom views: hypotheses, zoom cover, SIFT, triangulation",
        requires=("world",),
        params=dict(object_recognition.OBJECT_RECOGNITION_PARAMS),
        plot=episodes.plot_object_recognition,
    ),
    EpisodeKind(
        name="object_search",
        run=object_search.object_search,
        description="the object-search paper's Table I: guided tour, navigation graph, search at four nodes with RFCH, zoom cover and SIFT; judged from ground truth",
        requires=("world",),
        params=dict(object_search.OBJECT_SEARCH_PARAMS),
        plot=object_search.plot_object_search,
    ),
    EpisodeKind(
        name="fetch",
        run=fetch.fetch_episode,
        description="ratsim/Fetch-v0: tour, then fetch instructions (object, room) declared by the baseline agent, judged from ground truth",
        requires=("world",),
        params=dict(fetch.FETCH_PARAMS),
        plot=fetch.plot_fetch,
        progress_unit="instructions",
    ),
    EpisodeKind(
        name="suburb",
        run=suburb.suburb_episode,
        description="a car drives a town with one roof camera; camera-only RatSLAM maps it (the paper's St Lucia experiment)",
        requires=("preset",),
        params=dict(suburb.SUBURB_PARAMS),
        plot=suburb.plot_suburb,
    ),
))
