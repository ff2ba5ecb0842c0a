"""Typed configuration of the RatSLAM stack: one frozen dataclass per component, presets as data.

The defaults live here, once (pose cells, experience map, planning, system); the local view
and visual odometry defaults live in their own modules' dataclasses. Presets in
``ratslam/presets/*.json`` only override fields. Loading validates every key and value and
raises :class:`ConfigError` naming the file, the field and the value.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ratslam.errors import ConfigError

PRESET_DIR = Path(__file__).resolve().parent / "presets"


def _check(cond: bool, name: str, value: object, message: str) -> None:
    if not cond:
        raise ConfigError(message, field=name, value=value)


@dataclass(frozen=True)
class PoseCellConfig:
    """The 3-D continuous attractor network (paper 001 eq. 1-3; OpenRatSLAM kernel choices)."""

    dim_x: int = 30                      # cells along x'
    dim_y: int = 30                      # cells along y'
    dim_th: int = 36                     # cells along theta' (10 degrees each)
    cell_size_m: float = 0.25            # metres of odometry per x'/y' cell (RatChat: 0.25 m)
    exc_size: int = 7                    # excitatory kernel width (cells, odd)
    exc_var: float = 1.0                 # excitatory Gaussian variance (cells^2)
    inh_size: int = 5                    # inhibitory kernel width (cells, odd)
    inh_var: float = 2.0                 # inhibitory Gaussian variance (cells^2)
    global_inhibition: float = 2e-5      # phi in eq. 1
    inject_energy: float = 0.15          # delta in eq. 3
    association_rate: float = 1.0        # lambda in eq. 2
    view_decay_step: float = 1.0         # decay added each time the same template injects again
    view_decay_restore: float = 0.05     # decay restored per view event, for every template
    max_associations: int = 1            # pose-cell associations kept per template (eq. 2)
    association_radius: float = 3.0      # cells: a view seen within this of an association reuses it
    recent_templates_no_inject: int = 0  # the newest N templates do not inject (0: all inject)
    decode_radius: int = 3               # best-pose decoding neighbourhood half-width (7^3)

    def __post_init__(self) -> None:
        for name in ("dim_x", "dim_y", "dim_th"):
            v = getattr(self, name)
            _check(isinstance(v, int) and 5 <= v <= 1000, name, v, "must be an integer in [5, 1000]")
        for name in ("exc_size", "inh_size"):
            v = getattr(self, name)
            _check(isinstance(v, int) and v >= 1 and v % 2 == 1, name, v, "must be an odd integer >= 1")
            _check(v <= min(self.dim_x, self.dim_y, self.dim_th), name, v, "must not exceed the network size")
        for name in ("cell_size_m", "exc_var", "inh_var"):
            v = getattr(self, name)
            _check(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, name, v, "must be > 0")
        for name in ("global_inhibition", "inject_energy", "association_rate", "view_decay_step",
                     "view_decay_restore", "association_radius"):
            v = getattr(self, name)
            _check(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, name, v, "must be >= 0")
        _check(self.global_inhibition < 0.1, "global_inhibition", self.global_inhibition, "must be < 0.1")
        _check(isinstance(self.max_associations, int) and self.max_associations >= 1,
               "max_associations", self.max_associations, "must be an integer >= 1")
        _check(isinstance(self.recent_templates_no_inject, int) and self.recent_templates_no_inject >= 0,
               "recent_templates_no_inject", self.recent_templates_no_inject, "must be an integer >= 0")
        _check(isinstance(self.decode_radius, int) and 1 <= self.decode_radius <= min(self.dim_x, self.dim_y) // 2,
               "decode_radius", self.decode_radius, "must be an integer in [1, min(dim_x, dim_y) // 2]")

    @property
    def th_size_rad(self) -> float:
        """Radians of heading per theta' cell."""
        return 2.0 * math.pi / self.dim_th


@dataclass(frozen=True)
class ExperienceMapConfig:
    """Experiences, links, relaxation (eq. 8) and adaptation (papers 001 and 000)."""

    zone_radius_cells: float = 2.0       # r_a: activation zone radius in the (x', y') plane (cells)
    zone_theta_cells: float = 3.0        # theta_a: activation zone half-width in theta' (cells)
    correction: float = 0.5              # alpha of eq. 8 (per node, divided by its link count)
    relax_iterations: int = 20           # relaxation sweeps per update (all links at once)
    relax_tolerance_m: float = 1e-4      # stop sweeping when no experience moves more than this
    zone_offset_correction: bool = True  # place the robot within a re-entered zone, not at its centre
    #: match an experience's theta' zone after turning it by the view's relative angle (what
    #: the local view measured since the experience was made): a panorama seen facing the
    #: other way then re-enters the place's experiences instead of making new ones
    zone_view_rotation: bool = False
    #: a loop closure made after the robot has driven this far (m, odometry) without entering an
    #: experience it had made before is anchored on the view: the robot is placed at the
    #: target's own position (its heading from the pose cells) instead of at the pose-cell
    #: packet's offset, which by then carries the path-integration drift of the whole stretch,
    #: and the packet is moved by that drift to agree (0 = off: always the packet's offset)
    closure_anchor_distance_m: float = 0.0
    #: a loop closure (a link between experiences not yet linked) that would move the map by
    #: more than this fraction of the shortest way between the two over the map's links, plus
    #: closure_drift_floor_m, is refused and a new experience made instead: odometry cannot
    #: have drifted that far along that way, so the view that matched is a look-alike
    #: (0 = off: every closure the pose cells and the view agree on is taken)
    closure_drift_fraction: float = 0.0
    closure_drift_floor_m: float = 20.0
    #: a link records a drive: one longer than the odometry driven since the active experience
    #: (plus the offsets within the two experiences a view placed the robot at) plus this many
    #: metres was not driven, and is not made; the map moves on to its far end without it
    #: (0 = off). Only a placement by another sensor (relocate: a laser fix anchored on an
    #: experience across a wall) can make one: a link made next from there spanned the wall, and
    #: the planner took it for a way through
    undriven_link_m: float = 0.0
    solve_on_closure: bool = True        # on a loop closure, solve eq. 8's fixed point directly
    solve_min_error_m: float = 0.5       # ... when the new link's error exceeds this
    #: also solve eq. 8's fixed point after every this many new links (0 = off): the sweeps
    #: alone leave a long map short of it (office_large, 2,600 links: 0.72 m vs 0.65 m ATE).
    #: Not for the delivery navigator as it is: at 100 its quick run (seed 0) delivered 0 of 10
    #: (tour map 0.53 m against 0.41 m, 3 false links)
    solve_every_links: int = 0
    link_success_gain: float = 0.2       # confidence += gain * (1 - confidence) on a traversal
    link_failure_factor: float = 0.5     # confidence *= factor on a failed traversal
    link_min_confidence: float = 0.1     # links below this are removed from the map
    time_average: float = 0.3            # weight of a new traversal time in the link's running mean
    #: lifelong operation (IJRR 2010): at most one experience per this map radius (m; 0 = off,
    #: the map grows as papers 000 and 001 describe). When no experience matches and the
    #: active one, or one up to two links from it, lies within the radius of the robot's map
    #: position, the robot stays in (or moves to) that one instead of making a new one, and the
    #: view becomes a further view of it (it re-activates the experience later, as its own view
    #: would); ExperienceMap.prune() merges a grown map down to the same density
    prune_radius_m: float = 0.0
    #: with prune_radius_m: at most this many views (its own and further ones) per experience
    #: (0 = no limit). A view that matches no template, seen where the experience the robot
    #: would stay in or move to within the radius has this many already, is not learnt
    #: (RatSLAM.on_image asks before the local view learns): the frame counts as one with no
    #: view, so the templates stay bounded by the experiences, however often light, people and
    #: furniture change what the camera sees
    max_views: int = 0
    #: with prune_radius_m: after a prune (ExperienceMap.prune) the map refers to at most this many
    #: view templates (0 = no limit): further views go, those seen longest ago first, until it
    #: does (an experience's own view always stays). A memory budget like the paper's robot's
    #: ~1,000 templates: the views of a place kept are the ones it has looked like lately
    max_templates: int = 0
    #: relax only the experiences a change reached (new links' ends, then whoever their moves
    #: disturb) instead of sweeping every link: the cost per step follows the change, not the
    #: map's size (equal to the full sweeps within a few relax_tolerance_m; see relax())
    relax_local: bool = False
    #: view-anchored re-entry (0 = off): when this many frames in a row each match a template
    #: of an experience made at least reentry_min_age_s earlier, with activation at least
    #: reentry_min_activation and margin (ViewMatch.margin) at least reentry_min_margin, and
    #: each frame's experience lies within the odometry driven since the last plus
    #: reentry_tolerance_m of it in the map, the robot re-enters the last one at once (placed
    #: on it, heading from the view's rotation) and the pose-cell packet is moved there,
    #: instead of waiting for the injected views to drag the packet across the drift
    reentry_frames: int = 0
    reentry_min_activation: float = 0.85
    reentry_min_margin: float = 0.1
    reentry_min_age_s: float = 60.0
    reentry_tolerance_m: float = 1.0
    #: on entering an experience, take the robot's heading in its frame from the view's
    #: rotation since the experience was made (view_angle minus the one it was made with: a
    #: panorama measures it to a fraction of a degree) instead of the packet's theta' offset
    #: (10-degree cells); needs zone_view_rotation
    view_heading: bool = False

    def __post_init__(self) -> None:
        _check(not (self.view_heading is True and self.zone_view_rotation is not True), "view_heading", self.view_heading,
               "needs zone_view_rotation (the view angle each experience was made with)")
        for name in ("max_views", "max_templates", "reentry_frames"):
            v = getattr(self, name)
            _check(isinstance(v, int) and not isinstance(v, bool) and v >= 0, name, v, "must be an integer >= 0")
        _check(self.max_views == 0 or self.prune_radius_m > 0, "max_views", self.max_views,
               "needs prune_radius_m > 0 (a view is refused where a near experience has enough)")
        _check(self.max_templates == 0 or self.prune_radius_m > 0, "max_templates", self.max_templates,
               "needs prune_radius_m > 0 (the budget holds after a prune)")
        for name in ("reentry_min_activation", "reentry_min_margin", "reentry_min_age_s", "reentry_tolerance_m"):
            v = getattr(self, name)
            _check(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0,
                   name, v, "must be a finite number >= 0")
        for name in ("solve_on_closure", "zone_offset_correction", "zone_view_rotation", "relax_local", "view_heading"):
            _check(isinstance(getattr(self, name), bool), name, getattr(self, name), "must be true or false")
        for name in ("zone_radius_cells", "zone_theta_cells", "relax_tolerance_m", "solve_min_error_m"):
            v = getattr(self, name)
            _check(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, name, v, "must be > 0")
        _check(isinstance(self.prune_radius_m, (int, float)) and math.isfinite(self.prune_radius_m)
               and self.prune_radius_m >= 0, "prune_radius_m", self.prune_radius_m, "must be a finite number >= 0")
        _check(isinstance(self.closure_anchor_distance_m, (int, float)) and math.isfinite(self.closure_anchor_distance_m)
               and self.closure_anchor_distance_m >= 0, "closure_anchor_distance_m", self.closure_anchor_distance_m,
               "must be a finite number >= 0")
        for name in ("closure_drift_fraction", "closure_drift_floor_m", "undriven_link_m"):
            v = getattr(self, name)
            _check(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0,
                   name, v, "must be a finite number >= 0")
        for name in ("correction", "link_success_gain", "link_failure_factor", "link_min_confidence",
                     "time_average"):
            v = getattr(self, name)
            _check(isinstance(v, (int, float)) and 0 <= v <= 1, name, v, "must be in [0, 1]")
        _check(isinstance(self.solve_every_links, int) and not isinstance(self.solve_every_links, bool)
               and self.solve_every_links >= 0, "solve_every_links", self.solve_every_links, "must be an integer >= 0")
        _check(isinstance(self.relax_iterations, int) and 0 <= self.relax_iterations <= 10000,
               "relax_iterations", self.relax_iterations, "must be an integer in [0, 10000]")


@dataclass(frozen=True)
class PlanningConfig:
    """Temporal-map planning over the experience map."""

    min_confidence: float = 0.1          # links below this confidence are not planned over
    confidence_weighting: bool = True    # travel cost = time / confidence (+ failure_cost_s's term)
    #: what a failed try of a link costs beyond its own time (the stall that finds it shut, s):
    #: a link's cost is then the expected time to get across when a try succeeds with probability
    #: its confidence c, time / c + failure_cost_s * (1 - c) / c. 0 (time / c alone) makes a short
    #: link that failed cheap however often it failed (a false link through a wall: docs/lifelong.md)
    failure_cost_s: float = 0.0
    blocked_cost_s: float = 600.0        # added to a link that passes through a blocked zone (Planner.route(blocked=...))

    def __post_init__(self) -> None:
        _check(isinstance(self.min_confidence, (int, float)) and 0 <= self.min_confidence <= 1,
               "min_confidence", self.min_confidence, "must be in [0, 1]")
        _check(isinstance(self.blocked_cost_s, (int, float)) and math.isfinite(self.blocked_cost_s)
               and self.blocked_cost_s >= 0, "blocked_cost_s", self.blocked_cost_s, "must be a finite number >= 0")
        _check(isinstance(self.failure_cost_s, (int, float)) and math.isfinite(self.failure_cost_s)
               and self.failure_cost_s >= 0, "failure_cost_s", self.failure_cost_s, "must be a finite number >= 0")
        _check(isinstance(self.confidence_weighting, bool), "confidence_weighting",
               self.confidence_weighting, "must be true or false")


@dataclass(frozen=True)
class SystemConfig:
    """How the system is fed: which odometry and which camera of a log."""

    odometry: str = "wheel"              # "wheel" (on_odometry) or "visual" (from images)
    camera: str = "forward"              # camera name read from a log
    max_odometry_dt: float = 1.0         # seconds: a larger gap in odometry is an input error
    #: on a prune (RatSLAM.prune_map), retire the local view's templates that no surviving
    #: experience or further view refers to: they keep their ids but are never matched again
    #: (a view of such a place learns a new template). Without a prune nothing is retired, so
    #: maps made without pruning are the same either way. Off by default: in map_growth's loop
    #: with a prune every 0.03 h the retired views (of places the survivors still cover) were
    #: learnt again, indoor 300 -> 2,203 template ids in 0.3 h and 1.9 -> 3.3 ms a step
    #: (docs/lifelong.md)
    retire_templates: bool = False
    #: keep per-frame records (time, active experience, offset, per-stage ms, visual odometry):
    #: what scores a log's trajectory (RatSLAM.frame_map_poses) and times the stages. They grow
    #: about 72 B a frame (2.6 MB an hour at 10 Hz), in memory and in every saved state, whatever
    #: the map does; a robot that runs for days turns them off (the frame count still counts)
    record_frames: bool = True

    def __post_init__(self) -> None:
        for name in ("retire_templates", "record_frames"):
            _check(isinstance(getattr(self, name), bool), name, getattr(self, name), "must be true or false")
        _check(self.odometry in ("wheel", "visual"), "odometry", self.odometry, "must be 'wheel' or 'visual'")
        _check(isinstance(self.camera, str) and self.camera != "", "camera", self.camera, "must be a name")
        _check(isinstance(self.max_odometry_dt, (int, float)) and self.max_odometry_dt > 0,
               "max_odometry_dt", self.max_odometry_dt, "must be > 0")


def _local_view_config():
    from ratslam.local_view import LocalViewConfig

    return LocalViewConfig()


def _visual_odometry_config():
    from ratslam.visual_odometry import VisualOdometryConfig

    return VisualOdometryConfig()


@dataclass(frozen=True)
class RatSLAMConfig:
    """The whole stack's configuration: one section per component (the preset file's sections)."""

    local_view: Any = field(default_factory=_local_view_config)
    pose_cells: PoseCellConfig = field(default_factory=PoseCellConfig)
    experience_map: ExperienceMapConfig = field(default_factory=ExperienceMapConfig)
    visual_odometry: Any = field(default_factory=_visual_odometry_config)
    planning: PlanningConfig = field(default_factory=PlanningConfig)
    system: SystemConfig = field(default_factory=SystemConfig)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain JSON-able dict of every section and field (round-trips through from_dict)."""
        return {f.name: _section_to_dict(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _section_to_dict(section: Any) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(section):
        v = getattr(section, f.name)
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def _section_classes() -> dict[str, type]:
    from ratslam.local_view import LocalViewConfig
    from ratslam.visual_odometry import VisualOdometryConfig

    return {
        "local_view": LocalViewConfig,
        "pose_cells": PoseCellConfig,
        "experience_map": ExperienceMapConfig,
        "visual_odometry": VisualOdometryConfig,
        "planning": PlanningConfig,
        "system": SystemConfig,
    }


def _build_section(cls: type, base: Any, values: Mapping[str, Any], section: str, file: str | None) -> Any:
    if not isinstance(values, Mapping):
        raise ConfigError("must be an object", file=file, field=section, value=values)
    known = {f.name: f for f in dataclasses.fields(cls)}
    for key in values:
        if key not in known:
            raise ConfigError(f"unknown key (known: {', '.join(sorted(known))})", file=file,
                              field=f"{section}.{key}", value=values[key])
    kwargs = {}
    for key, value in values.items():
        current = getattr(base, key)
        if value is None and "None" in str(known[key].type):   # an optional field (``int | None``) left unset
            kwargs[key] = None
            continue
        if isinstance(current, bool) and not isinstance(value, bool):
            raise ConfigError("must be true or false", file=file, field=f"{section}.{key}", value=value)
        if isinstance(current, int) and not isinstance(current, bool):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ConfigError("must be an integer", file=file, field=f"{section}.{key}", value=value)
        if isinstance(current, float):
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ConfigError("must be a number", file=file, field=f"{section}.{key}", value=value)
            value = float(value)
        if isinstance(current, str) and not isinstance(value, str):
            raise ConfigError("must be a string", file=file, field=f"{section}.{key}", value=value)
        if isinstance(current, tuple):
            if not isinstance(value, (list, tuple)):
                raise ConfigError("must be a list", file=file, field=f"{section}.{key}", value=value)
            value = tuple(value)
        kwargs[key] = value
    try:
        return dataclasses.replace(base, **kwargs)
    except ConfigError as exc:
        fld = f"{section}.{exc.field}" if exc.field else section
        raise ConfigError(exc.message, file=file, field=fld,
                          value=exc.value if exc.has_value else None) from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc), file=file, field=section, value=dict(values)) from None


def config_from_dict(data: Mapping[str, Any], *, base: RatSLAMConfig | None = None,
                     file: str | None = None) -> RatSLAMConfig:
    """Override ``base`` (the defaults when None) with a ``{section: {field: value}}`` mapping."""
    if not isinstance(data, Mapping):
        raise ConfigError("must be a JSON object of sections", file=file, value=type(data).__name__)
    base = RatSLAMConfig() if base is None else base
    classes = _section_classes()
    sections = {}
    for name, values in data.items():
        if name == "description":
            continue
        if name not in classes:
            raise ConfigError(f"unknown section (known: {', '.join(classes)})", file=file, field=name,
                              value=values)
        sections[name] = _build_section(classes[name], getattr(base, name), values, name, file)
    return dataclasses.replace(base, **sections)


def preset_names() -> list[str]:
    """Names of the shipped presets (files in ``ratslam/presets``)."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.json"))


def _read_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror}", file=str(path)) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}",
                          file=str(path)) from None


def load_config(preset: str | None = "indoor", config_file: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None) -> RatSLAMConfig:
    """Defaults <- preset (a shipped name or a JSON path) <- config file <- overrides dict."""
    cfg = RatSLAMConfig()
    if preset is not None:
        path = Path(preset)
        if not (path.suffix == ".json" or path.exists()):
            path = PRESET_DIR / f"{preset}.json"
            if not path.exists():
                raise ConfigError(f"unknown preset (known: {', '.join(preset_names())})",
                                  field="preset", value=preset)
        cfg = config_from_dict(_read_json(path), base=cfg, file=str(path))
    if config_file is not None:
        path = Path(config_file)
        cfg = config_from_dict(_read_json(path), base=cfg, file=str(path))
    if overrides:
        cfg = config_from_dict(overrides, base=cfg, file="<overrides>")
    return cfg
