"""Benchmark scenarios: one JSON data file each under ``benchmarks/scenarios/``.

A scenario names the episode *kind* that runs it (see :mod:`benchmarks.harness.registry`), the
world (a built-in floor name, or ``{"generated": true}`` for a floor generated from each
episode's seed), the route or task, sensors, odometry noise, duration, the stack's preset,
the seeds to run, the metrics it reports (with their better direction) and the
ground-truth thresholds they must meet, its tags, a one-line description, an optional
``quick`` variant (overrides merged over the base) and the paper's figures to print beside
ours. Loading is strict: every problem is a :class:`ScenarioError` naming file, field and
value. Defaults live once, in :class:`Scenario`'s field defaults.

Thresholds hold on every seed (``"over": "every"``, the default) unless one says
``"over": "mean"``. A quick variant's ``thresholds`` merge with the base's *by bound*
(:func:`merge_thresholds`): a quick threshold replaces the base's threshold on the same
bound, i.e. the same metric, the same side (upper ``<``/``<=``, lower ``>``/``>=``, exact
``==``), the same ``over`` and the same ``ref`` (or both absolute); any other quick
threshold is added. So a quick variant can relax a bound or add one, never drop one.
Within one list two thresholds on the same bound are an error. A quick variant must run
at least two seeds (:data:`MIN_QUICK_SEEDS`), so a seed-dependent failure shows in CI.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import operator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from benchmarks.harness.errors import ScenarioError

TAGS = ("smoke", "paper", "long")
DIRECTIONS = ("lower", "higher", "none")
OPERATORS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le,
    "<": operator.lt,
    ">=": operator.ge,
    ">": operator.gt,
    "==": operator.eq,
}
REDUCTIONS = ("every", "mean")
SIDES = {"<": "upper", "<=": "upper", ">": "lower", ">=": "lower", "==": "exact"}
MIN_QUICK_SEEDS = 2

# Fields a ``quick`` variant may not change: they are the scenario's identity.
_FIXED_IN_QUICK = ("name", "kind", "quick", "tags", "description")


@dataclass(frozen=True)
class MetricSpec:
    """A reported metric: which direction is better, its unit, whether it is a timing.

    Timing metrics (wall-clock derived, e.g. ``ms_per_frame``) differ between runs of the
    same seed; every other metric must be reproduced exactly by the same seed.
    """

    name: str
    better: str = "none"
    unit: str = ""
    timing: bool = False
    description: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"better": self.better, "unit": self.unit, "timing": self.timing, "description": self.description}


@dataclass(frozen=True)
class Threshold:
    """``metric op value`` or ``metric op factor * ref`` (``ref`` another metric of the episode).

    ``over="every"`` demands it of each episode; ``over="mean"`` of the means over episodes.
    """

    metric: str
    op: str
    value: float | None = None
    ref: str | None = None
    factor: float = 1.0
    over: str = "every"

    @property
    def label(self) -> str:
        if self.ref is None:
            rhs = _fmt(self.value)
        else:
            rhs = self.ref if self.factor == 1.0 else f"{_fmt(self.factor)} x {self.ref}"
        prefix = "mean " if self.over == "mean" else ""
        return f"{prefix}{self.metric} {self.op} {rhs}"

    @property
    def key(self) -> tuple[str, str, str, str | None]:
        """Which bound this is: (metric, side, over, ref); a quick threshold replaces the same key."""
        return (self.metric, SIDES[self.op], self.over, self.ref)

    def bound(self, metrics: Mapping[str, float]) -> float:
        """The right-hand side for one episode's (or the means') metrics."""
        if self.ref is None:
            return float(self.value)
        return self.factor * float(metrics[self.ref])

    def holds(self, metrics: Mapping[str, float]) -> bool:
        return bool(OPERATORS[self.op](float(metrics[self.metric]), self.bound(metrics)))

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"metric": self.metric, "op": self.op, "over": self.over}
        if self.ref is None:
            out["value"] = self.value
        else:
            out["ref"], out["factor"] = self.ref, self.factor
        return out


@dataclass(frozen=True)
class PaperFigure:
    """One of the paper's figures, printed beside ours (``metric`` links it to our column)."""

    label: str
    paper: float | str
    metric: str | None = None
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "paper": self.paper, "metric": self.metric, "note": self.note}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (the base, or the base with its ``quick`` overrides merged)."""

    name: str
    kind: str
    description: str
    tags: tuple[str, ...]
    seeds: tuple[int, ...]
    metrics: tuple[MetricSpec, ...]
    thresholds: tuple[Threshold, ...] = ()
    world: str | dict | None = None
    route: str | None = None
    task: dict | None = None
    sensors: dict | None = None
    odometry_noise: dict | str | None = None
    sim: dict | None = None
    duration_s: float | None = None
    preset: str | None = None
    config_overrides: dict | None = None
    params: dict = field(default_factory=dict)
    paper_source: str = ""
    paper: tuple[PaperFigure, ...] = ()
    quick_overrides: dict | None = None
    is_quick: bool = False
    file: str | None = None

    # -- derived views -------------------------------------------------------------
    @property
    def metric_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.metrics)

    def metric(self, name: str) -> MetricSpec:
        for spec in self.metrics:
            if spec.name == name:
                return spec
        raise KeyError(name)

    @property
    def generated_world(self) -> bool:
        return isinstance(self.world, dict) and bool(self.world.get("generated"))

    @property
    def has_quick(self) -> bool:
        return self.quick_overrides is not None

    def to_dict(self) -> dict[str, Any]:
        """The scenario as run, JSON-ready (the form stored in ``results.json``)."""
        out: dict[str, Any] = {
            "name": self.name,
            "kind": self.kind,
            "description": self.description,
            "tags": list(self.tags),
            "seeds": list(self.seeds),
            "metrics": {m.name: m.to_dict() for m in self.metrics},
            "thresholds": [t.to_dict() for t in self.thresholds],
            "params": copy.deepcopy(self.params),
            "quick_variant": self.is_quick,
        }
        for key in ("world", "route", "task", "sensors", "odometry_noise", "sim", "duration_s", "preset", "config_overrides"):
            value = getattr(self, key)
            if value is not None:
                out[key] = copy.deepcopy(value)
        if self.paper:
            out["paper"] = {"source": self.paper_source, "figures": [p.to_dict() for p in self.paper]}
        return out

    def digest(self) -> str:
        """Hash of everything that determines an episode's result.

        Seeds, wording, tags, the paper's figures, metric specs and thresholds are left out:
        changing how results are judged re-scores finished episodes without re-running them.
        """
        data = self.to_dict()
        for key in ("seeds", "description", "tags", "paper", "metrics", "thresholds"):
            data.pop(key, None)
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def variant(self, quick: bool) -> "Scenario":
        """The base scenario, or its ``quick`` variant (overrides merged over the base)."""
        if not quick:
            return self
        if self.quick_overrides is None:
            raise ScenarioError("scenario has no quick variant", file=self.file, field="quick")
        overrides = dict(self.quick_overrides)
        quick_thresholds = overrides.pop("thresholds", None)
        raw = merge(_raw_of(self), overrides)
        raw.pop("quick", None)
        if quick_thresholds is not None:
            # validated on their own, so an error names quick.thresholds[i] as written in the file
            v = _Validator(self.file, "quick.")
            names = {m.name for m in v.metrics(raw["metrics"])}
            raw["thresholds"] = [t.to_dict() for t in merge_thresholds(self.thresholds, v.thresholds(quick_thresholds, names))]
        merged = parse_scenario(raw, name=self.name, file=self.file, where="quick.")
        if len(merged.seeds) < MIN_QUICK_SEEDS:
            inherited = "" if "seeds" in overrides else " (inherited from the base: give quick.seeds)"
            raise ScenarioError(f"a quick variant must run at least {MIN_QUICK_SEEDS} seeds{inherited}",
                                file=self.file, field="quick.seeds", value=list(merged.seeds))
        return _replace(merged, quick_overrides=copy.deepcopy(self.quick_overrides), is_quick=True)


# -- loading and validation ---------------------------------------------------------

_ALLOWED = {
    "name", "kind", "description", "tags", "seeds", "metrics", "thresholds", "world", "route", "task",
    "sensors", "odometry_noise", "sim", "duration_s", "preset", "config_overrides", "params", "paper", "quick",
}
_REQUIRED = ("kind", "description", "tags", "seeds", "metrics")


def load_scenario(path: str | Path) -> Scenario:
    """Read and strictly validate one scenario file (the base; see :meth:`Scenario.variant`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError("scenario file not found", file=path) from None
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file: {exc.strerror}", file=path) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", file=path) from None
    return parse_scenario(data, name=path.stem, file=str(path))


def parse_scenario(data: Any, *, name: str, file: str | None = None, where: str = "") -> Scenario:
    """Validate a scenario mapping; ``where`` prefixes field names (``quick.`` for a variant)."""
    v = _Validator(file, where)
    if not isinstance(data, Mapping):
        raise ScenarioError("a scenario must be a JSON object", file=file, value=type(data).__name__)
    for key in data:
        if key not in _ALLOWED:
            v.fail(key, data[key], f"unknown field; allowed: {', '.join(sorted(_ALLOWED))}")
    for key in _REQUIRED:
        if key not in data:
            v.fail(key, None, "missing required field", has_value=False)
    if "name" in data and data["name"] != name:
        v.fail("name", data["name"], f"must match the file name {name!r}")

    kind = v.string("kind", data["kind"])
    description = v.string("description", data["description"])
    if "\n" in description:
        v.fail("description", description, "must be one line")
    tags = v.tags(data["tags"])
    seeds = v.seeds(data["seeds"])
    metrics = v.metrics(data["metrics"])
    names = {m.name for m in metrics}
    thresholds = v.thresholds(data.get("thresholds", []), names)
    world = v.world(data.get("world"))
    route = v.optional_string("route", data.get("route"))
    task = v.optional_mapping("task", data.get("task"))
    sensors = v.optional_mapping("sensors", data.get("sensors"))
    noise = data.get("odometry_noise")
    if not (noise is None or noise in ("default", "none")):
        noise = v.optional_mapping("odometry_noise", noise, hint='an object of noise fields, "default" or "none"')
    sim = v.optional_mapping("sim", data.get("sim"))
    duration = data.get("duration_s")
    if duration is not None:
        duration = v.positive("duration_s", duration)
    preset = v.optional_string("preset", data.get("preset"))
    overrides = v.optional_mapping("config_overrides", data.get("config_overrides"))
    params = v.optional_mapping("params", data.get("params")) or {}
    paper_source, paper = v.paper(data.get("paper"), names)
    quick = data.get("quick")
    if quick is not None:
        quick = v.optional_mapping("quick", quick)
        for key in quick:
            if key in _FIXED_IN_QUICK:
                v.fail(f"quick.{key}", quick[key], "a quick variant cannot change this field")
            if key not in _ALLOWED:
                v.fail(f"quick.{key}", quick[key], f"unknown field; allowed: {', '.join(sorted(_ALLOWED))}")
    scenario = Scenario(
        name=name, kind=kind, description=description, tags=tags, seeds=seeds, metrics=metrics,
        thresholds=thresholds, world=world, route=route, task=task, sensors=sensors, odometry_noise=noise,
        sim=sim, duration_s=duration, preset=preset, config_overrides=overrides, params=dict(params),
        paper_source=paper_source, paper=paper, quick_overrides=quick, file=file,
    )
    if quick is not None and not where:
        scenario.variant(True)  # validate the merged quick variant now, not at run time
    return scenario


def _member(value: Any, choices) -> bool:
    """``value in choices`` for a name from a user's file (a list or an object there is no name)."""
    return isinstance(value, str) and value in choices


class _Validator:
    """Field checks that raise :class:`ScenarioError` naming file, field and value."""

    def __init__(self, file: str | None, where: str) -> None:
        self.file, self.where = file, where

    def fail(self, fieldname: str, value: Any, message: str, has_value: bool = True):
        kwargs = {"value": value} if has_value else {}
        raise ScenarioError(message, file=self.file, field=f"{self.where}{fieldname}", **kwargs)

    def string(self, name: str, value: Any) -> str:
        if not isinstance(value, str) or not value.strip():
            self.fail(name, value, "must be a non-empty string")
        return value

    def optional_string(self, name: str, value: Any) -> str | None:
        return None if value is None else self.string(name, value)

    def optional_mapping(self, name: str, value: Any, hint: str = "an object") -> dict | None:
        if value is None:
            return None
        if not isinstance(value, Mapping):
            self.fail(name, value, f"must be {hint}")
        return copy.deepcopy(dict(value))

    def number(self, name: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(name, value, "must be a finite number")
        return float(value)

    def positive(self, name: str, value: Any) -> float:
        number = self.number(name, value)
        if number <= 0:
            self.fail(name, value, "must be positive")
        return number

    def tags(self, value: Any) -> tuple[str, ...]:
        if not isinstance(value, list) or not value:
            self.fail("tags", value, f"must be a non-empty list of {', '.join(TAGS)}")
        for i, tag in enumerate(value):
            if not _member(tag, TAGS):
                self.fail(f"tags[{i}]", tag, f"unknown tag; choose from {', '.join(TAGS)}")
        return tuple(value)

    def seeds(self, value: Any) -> tuple[int, ...]:
        if not isinstance(value, list) or not value:
            self.fail("seeds", value, "must be a non-empty list of integers")
        for i, seed in enumerate(value):
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                self.fail(f"seeds[{i}]", seed, "must be a non-negative integer")
        if len(set(value)) != len(value):
            self.fail("seeds", value, "seeds must be distinct")
        return tuple(value)

    def metrics(self, value: Any) -> tuple[MetricSpec, ...]:
        if not isinstance(value, Mapping) or not value:
            self.fail("metrics", value, 'must be a non-empty object: metric -> "lower" | "higher" | "none" | {better, unit, timing}')
        specs = []
        for metric, spec in value.items():
            where = f"metrics.{metric}"
            if isinstance(spec, str):
                spec = {"better": spec}
            if not isinstance(spec, Mapping):
                self.fail(where, spec, 'must be "lower", "higher", "none" or an object')
            unknown = set(spec) - {"better", "unit", "timing", "description"}
            if unknown:
                self.fail(f"{where}.{sorted(unknown)[0]}", spec[sorted(unknown)[0]], "unknown field; allowed: better, unit, timing, description")
            better = spec.get("better", "none")
            if not _member(better, DIRECTIONS):
                self.fail(f"{where}.better", better, f"choose from {', '.join(DIRECTIONS)}")
            timing = spec.get("timing", False)
            if not isinstance(timing, bool):
                self.fail(f"{where}.timing", timing, "must be true or false")
            unit = spec.get("unit", "")
            if not isinstance(unit, str):
                self.fail(f"{where}.unit", unit, "must be a string")
            description = spec.get("description", "")
            if not isinstance(description, str):
                self.fail(f"{where}.description", description, "must be a string")
            specs.append(MetricSpec(metric, better, unit, timing, description))
        return tuple(specs)

    def thresholds(self, value: Any, names: set[str]) -> tuple[Threshold, ...]:
        if not isinstance(value, list):
            self.fail("thresholds", value, "must be a list")
        out = []
        for i, item in enumerate(value):
            where = f"thresholds[{i}]"
            if not isinstance(item, Mapping):
                self.fail(where, item, "must be an object {metric, op, value | ref [, factor] [, over]}")
            unknown = set(item) - {"metric", "op", "value", "ref", "factor", "over"}
            if unknown:
                key = sorted(unknown)[0]
                self.fail(f"{where}.{key}", item[key], "unknown field; allowed: metric, op, value, ref, factor, over")
            metric = item.get("metric")
            if not _member(metric, names):
                self.fail(f"{where}.metric", metric, f"not one of the scenario's metrics ({', '.join(sorted(names))})")
            op = item.get("op")
            if not _member(op, OPERATORS):
                self.fail(f"{where}.op", op, f"choose from {' '.join(OPERATORS)}")
            has_value, has_ref = "value" in item, "ref" in item
            if has_value == has_ref:
                self.fail(where, dict(item), "give exactly one of value (absolute) and ref (another metric)")
            value_ = ref = None
            factor = 1.0
            if has_value:
                value_ = self.number(f"{where}.value", item["value"])
                if "factor" in item:
                    self.fail(f"{where}.factor", item["factor"], "factor goes with ref, not value")
            else:
                ref = item["ref"]
                if not _member(ref, names):
                    self.fail(f"{where}.ref", ref, f"not one of the scenario's metrics ({', '.join(sorted(names))})")
                factor = self.number(f"{where}.factor", item.get("factor", 1.0))
            over = item.get("over", "every")
            if not _member(over, REDUCTIONS):
                self.fail(f"{where}.over", over, f"choose from {', '.join(REDUCTIONS)}")
            threshold = Threshold(metric, op, value_, ref, factor, over)
            for j, other in enumerate(out):
                if other.key == threshold.key:
                    self.fail(where, dict(item), f"bounds the same as thresholds[{j}] ({other.label}): same metric, side, over and ref; keep one")
            out.append(threshold)
        return tuple(out)

    def world(self, value: Any) -> str | dict | None:
        if value is None or isinstance(value, str):
            return None if value is None else self.string("world", value)
        if isinstance(value, Mapping):
            unknown = set(value) - {"generated", "params"}
            if unknown:
                key = sorted(unknown)[0]
                self.fail(f"world.{key}", value[key], "unknown field; allowed: generated, params")
            if value.get("generated") is not True:
                self.fail("world.generated", value.get("generated"), "must be true (or give a built-in floor name)")
            params = value.get("params", {})
            if not isinstance(params, Mapping):
                self.fail("world.params", params, "must be an object")
            return {"generated": True, **({"params": dict(params)} if params else {})}
        self.fail("world", value, 'must be a built-in floor name or {"generated": true}')

    def paper(self, value: Any, names: set[str]) -> tuple[str, tuple[PaperFigure, ...]]:
        if value is None:
            return "", ()
        if not isinstance(value, Mapping) or set(value) - {"source", "figures"}:
            self.fail("paper", value, "must be an object {source, figures: [{label, paper, metric?, note?}]}")
        source = value.get("source", "")
        if not isinstance(source, str):
            self.fail("paper.source", source, "must be a string")
        figures = value.get("figures", [])
        if not isinstance(figures, list):
            self.fail("paper.figures", figures, "must be a list")
        out = []
        for i, item in enumerate(figures):
            where = f"paper.figures[{i}]"
            if not isinstance(item, Mapping) or set(item) - {"label", "paper", "metric", "note"}:
                self.fail(where, item, "must be an object {label, paper, metric?, note?}")
            label = self.string(f"{where}.label", item.get("label"))
            paper = item.get("paper")
            if isinstance(paper, bool) or not isinstance(paper, (int, float, str)):
                self.fail(f"{where}.paper", paper, "must be a number or a string")
            metric = item.get("metric")
            if metric is not None and not _member(metric, names):
                self.fail(f"{where}.metric", metric, f"not one of the scenario's metrics ({', '.join(sorted(names))})")
            note = item.get("note", "")
            if not isinstance(note, str):
                self.fail(f"{where}.note", note, "must be a string")
            out.append(PaperFigure(label, paper, metric, note))
        return source, tuple(out)


# -- helpers ------------------------------------------------------------------------

def merge(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Deep-merge ``overrides`` over ``base``: nested objects merge, everything else replaces."""
    out = copy.deepcopy(dict(base))
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def merge_thresholds(base: tuple[Threshold, ...], quick: tuple[Threshold, ...]) -> tuple[Threshold, ...]:
    """The base's thresholds with each quick one replacing the base's on the same bound (:attr:`Threshold.key`).

    Quick thresholds on a new bound are appended; every base threshold is kept (relaxed or not).
    """
    out = list(base)
    where = {t.key: i for i, t in enumerate(base)}
    for threshold in quick:
        if threshold.key in where:
            out[where[threshold.key]] = threshold
        else:
            out.append(threshold)
    return tuple(out)


def _raw_of(scenario: Scenario) -> dict[str, Any]:
    """The scenario back in file form (for merging a quick variant over it)."""
    raw = scenario.to_dict()
    raw.pop("quick_variant")
    raw.pop("name")
    if "paper" not in raw and scenario.paper_source:
        raw["paper"] = {"source": scenario.paper_source, "figures": []}
    return raw


def _replace(scenario: Scenario, **changes: Any) -> Scenario:
    import dataclasses

    return dataclasses.replace(scenario, **changes)


def _fmt(x: float | None) -> str:
    if x is None:
        return "?"
    return f"{x:g}"
