"""Errors raised by the task layer."""

from ratslam.errors import RatsimError


class TaskError(RatsimError):
    """A task was configured or driven incorrectly (bad option, bad action)."""


def check_config_fields(config: object, section: str, *, positive: tuple[str, ...] = (),
                        fractions: tuple[str, ...] = (), signed: tuple[str, ...] = (),
                        at_least_one: tuple[str, ...] = (),
                        choices: dict[str, tuple[str, ...]] | None = None) -> None:
    """Check a frozen config dataclass's scalar fields by their declared type.

    bool fields must be bools; int fields integers >= 0 (>= 1 if in ``at_least_one``);
    float fields finite numbers >= 0 (> 0 if in ``positive``, <= 1 if in ``fractions``, of
    either sign if in ``signed``);
    str fields one of ``choices[name]`` where given. Nested configs check themselves.
    Raises :class:`TaskError` naming ``section.field`` and the value.
    """
    import math
    from dataclasses import fields
    from numbers import Integral, Real

    for f in fields(config):
        v = getattr(config, f.name)
        name = f"{section}.{f.name}"
        kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        if kind == "bool":
            if not isinstance(v, bool):
                raise TaskError("must be true or false", field=name, value=v)
        elif kind == "int":
            low = 1 if f.name in at_least_one else 0
            if not (isinstance(v, Integral) and not isinstance(v, bool) and v >= low):
                raise TaskError(f"must be an integer >= {low}", field=name, value=v)
        elif kind == "float":
            number = isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(v)
            if f.name in signed:
                if not number:
                    raise TaskError("must be a finite number", field=name, value=v)
            elif not number or v < 0 or (f.name in positive and v == 0):
                raise TaskError("must be a finite number " + ("> 0" if f.name in positive else ">= 0"), field=name, value=v)
            if f.name in fractions and v > 1:
                raise TaskError("must be in [0, 1]", field=name, value=v)
        elif kind == "str" and choices and f.name in choices and v not in choices[f.name]:
            raise TaskError("must be one of " + ", ".join(repr(c) for c in choices[f.name]), field=name, value=v)
