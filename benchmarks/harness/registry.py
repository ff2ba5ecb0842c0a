"""Where scenarios and episode kinds are found.

Scenario names map to the JSON files in ``benchmarks/scenarios/`` (a path to any scenario
file works too); tags group them into suites. Episode *kinds* map to the functions
that run one episode of a scenario, with the scenario fields and ``params`` each kind needs
and an optional function drawing its per-task plots; they live above the harness (the
built-in ones in :mod:`benchmarks.kinds`, registered by :mod:`benchmarks.kinds.builtin`) with :func:`register`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from benchmarks.harness.errors import ScenarioError
from benchmarks.harness.scenario import TAGS, Scenario, load_scenario

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"


@dataclass(frozen=True)
class EpisodeKind:
    """An episode kind: its function, the scenario fields it needs, its ``params`` defaults.

    ``run(ctx) -> dict`` gets an :class:`benchmarks.harness.context.EpisodeContext` and returns
    the episode's metrics, writing any artifacts into ``ctx.out_dir``.
    ``plot(records, scenario, plot_dir) -> list[Path]`` draws per-task plots (optional).
    ``progress_unit``: what ``ctx.report(done, total)`` counts, as the progress bar names it.
    """

    name: str
    run: Callable[..., dict]
    description: str
    requires: tuple[str, ...] = ()
    params: dict[str, Any] = field(default_factory=dict)
    plot: Callable[..., list] | None = None
    progress_unit: str = "frames"


KIND_PACKAGES = ("benchmarks.kinds.builtin",)  # imported on first use; each registers its kinds with register()
_KINDS: dict[str, EpisodeKind] = {}


def register(episode_kind: EpisodeKind) -> EpisodeKind:
    """Make ``episode_kind`` runnable by name (a second kind of the same name is an error)."""
    known = _KINDS.get(episode_kind.name)
    if known is not None and known is not episode_kind:
        raise ScenarioError("an episode kind of this name is registered already", field="kind", value=episode_kind.name)
    _KINDS[episode_kind.name] = episode_kind
    return episode_kind


def kinds() -> dict[str, EpisodeKind]:
    """Every registered episode kind by name, the built-in ones (``KIND_PACKAGES``) loaded first.

    The harness names the packages of kinds rather than importing them, so the kinds
    (which use the harness) sit above it and nothing here imports them at module level
    (a package imported already is only looked up)."""
    for package in KIND_PACKAGES:
        importlib.import_module(package)
    return _KINDS


def kind(name: str, *, file: str | None = None) -> EpisodeKind:
    """The episode kind called ``name`` (ScenarioError listing the known kinds otherwise)."""
    known = kinds()
    try:
        return known[name]
    except KeyError:
        raise ScenarioError(f"unknown episode kind; known: {', '.join(sorted(known))}", file=file, field="kind", value=name) from None


def scenario_names() -> list[str]:
    """The built-in scenarios, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.json"))


def scenario_path(name: str) -> Path:
    """File of a built-in scenario, or ``name`` itself when it is a path to a ``.json`` file."""
    candidate = Path(name)
    if name.endswith(".json") or candidate.parent != Path("."):
        if not candidate.is_file():
            raise ScenarioError("scenario file not found", file=name)
        return candidate
    path = SCENARIO_DIR / f"{name}.json"
    if not path.is_file():
        raise ScenarioError(f"unknown scenario; available: {', '.join(scenario_names()) or '(none)'}", field="scenario", value=name)
    return path


def load(name: str, *, quick: bool = False) -> Scenario:
    """Load and validate a scenario by name or path, checked against its episode kind."""
    scenario = load_scenario(scenario_path(name))
    check_kind(scenario)
    return scenario.variant(quick) if quick else scenario


def check_kind(scenario: Scenario) -> None:
    """The scenario (and its quick variant) gives every field its kind needs; params are known."""
    episode_kind = kind(scenario.kind, file=scenario.file)
    check_world(scenario)
    variants = [scenario] + ([scenario.variant(True)] if scenario.has_quick and not scenario.is_quick else [])
    for variant in variants:
        prefix = "quick." if variant.is_quick else ""
        for required in episode_kind.requires:
            if getattr(variant, required) is None:
                raise ScenarioError(f"kind {scenario.kind!r} needs this field", file=scenario.file, field=f"{prefix}{required}")
        for key, value in variant.params.items():
            if key not in episode_kind.params:
                raise ScenarioError(
                    f"unknown param of kind {scenario.kind!r}; known: {', '.join(sorted(episode_kind.params)) or '(none)'}",
                    file=scenario.file, field=f"{prefix}params.{key}", value=value,
                )
            default = episode_kind.params[key]
            if default is not None and not _same_type(default, value):
                raise ScenarioError(
                    f"must be of type {type(default).__name__}", file=scenario.file, field=f"{prefix}params.{key}", value=value
                )


def check_world(scenario: Scenario) -> None:
    """A world named by string is a built-in floor plan or an existing floor-plan file."""
    world = scenario.world
    if not isinstance(world, str):
        return
    if world.endswith(".json") or "/" in world:
        if not Path(world).is_file():
            raise ScenarioError("floor-plan file not found", file=scenario.file, field="world", value=world)
        return
    from sim.floorplan import builtin_floorplans

    floors = builtin_floorplans()
    if world not in floors:
        raise ScenarioError(f"unknown built-in floor; available: {', '.join(floors)}", file=scenario.file, field="world", value=world)


def params_of(scenario: Scenario) -> dict[str, Any]:
    """The kind's params defaults overridden by the scenario's ``params``."""
    return {**kind(scenario.kind).params, **scenario.params}


def suite(tag: str) -> list[str]:
    """Names of the built-in scenarios carrying ``tag``."""
    if tag not in TAGS:
        raise ScenarioError(f"unknown tag; choose from {', '.join(TAGS)}", field="tag", value=tag)
    return [name for name in scenario_names() if tag in load_scenario(SCENARIO_DIR / f"{name}.json").tags]


def _same_type(default: Any, value: Any) -> bool:
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(default, bool) and isinstance(value, bool)
    if isinstance(default, (int, float)):
        return isinstance(value, (int, float))
    return isinstance(value, type(default))
