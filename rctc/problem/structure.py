"""Structural validation of a raw config by its JSON Schema (``schema/config.schema.json``).

The schema (draft 2020-12) holds every structural rule of a config: unknown keys, types,
required fields, enums, static array lengths and the constant numeric ranges (SI units).
:func:`structural_problems` validates a raw dict with :class:`jsonschema.Draft202012Validator`
(``iter_errors`` gives every error with its path), sorts the errors by path, and turns each into
an :class:`~rctc.errors.InputError` with the field spelling of the config (``gains.kv``,
``model.links[1].mass``) and a message that says what is valid (``a number in (0, 1e6] kg``).

The wording comes from annotations in the schema (keywords the validator ignores):
``x-unit`` (unit of a number), ``x-expected`` (what a valid value is), ``x-expected-<keyword>``
(the same for one failing keyword), ``x-hint`` and ``x-hint-above`` (a hint, always / when a
number is above its range).  Without them the expected text is generated from the numeric
keywords.  Numbers are *finite* reals (TOML ``inf``/``nan`` are type errors: "a finite number"),
and integers are Python ``int`` (``1.0`` is not an integer; booleans are neither).

The physics checks that depend on other fields stay in :mod:`rctc.problem.config`.
"""
from __future__ import annotations

import difflib
import functools
import json
import math
import re
from collections.abc import Sequence
from importlib import resources
from typing import Any

from jsonschema import Draft202012Validator, validators

from rctc.errors import InputError

__all__ = ["MISSING", "config_schema", "structural_problems", "field_of"]


class _Missing:
    def __repr__(self) -> str:
        return "<missing>"


#: the "received" value of a required field that is absent
MISSING = _Missing()


def _is_number(checker, x) -> bool:
    if isinstance(x, bool):
        return False
    if isinstance(x, int):
        return True                    # math.isfinite(10**400) would overflow
    return isinstance(x, float) and math.isfinite(x)


def _is_integer(checker, x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


_Validator = validators.extend(
    Draft202012Validator,
    type_checker=Draft202012Validator.TYPE_CHECKER.redefine_many(
        {"number": _is_number, "integer": _is_integer}))


@functools.cache
def _schema_text() -> str:
    return resources.files("rctc").joinpath("problem", "schema", "config.schema.json").read_text("utf-8")


def config_schema() -> dict:
    """The JSON Schema of a config (a fresh copy)."""
    return json.loads(_schema_text())


@functools.cache
def _validator():
    schema = config_schema()
    Draft202012Validator.check_schema(schema)
    return _Validator(schema)


def field_of(path: Sequence) -> str:
    """The config spelling of a JSON path: ``("model", "links", 1, "mass")`` -> ``model.links[1].mass``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _join(field_: str, key: Any) -> str:
    return f"{field_}.{key}" if field_ else str(key)


def _fmt(x: float) -> str:
    return f"{x:g}".replace("e+0", "e").replace("e+", "e")


def _bounds(s: dict) -> tuple:
    lo = s.get("minimum", s.get("exclusiveMinimum"))
    hi = s.get("maximum", s.get("exclusiveMaximum"))
    return lo, "minimum" in s, hi, "maximum" in s


def _base_text(s: dict) -> str:
    """What a valid value is, from ``x-expected`` or the numeric keywords of ``s``."""
    if "x-expected" in s:
        return s["x-expected"]
    types = s.get("type")
    types = [types] if isinstance(types, str) else list(types or [])
    lo, lo_in, hi, hi_in = _bounds(s)
    unit = f" {s['x-unit']}" if "x-unit" in s else ""
    if "integer" in types:
        if hi is not None:
            return f"an integer in [{lo}, {hi}]"
        return f"an integer >= {lo}" if lo is not None else "an integer"
    if "number" in types:
        if lo is not None and hi is not None:
            return (f"a number in {'[' if lo_in else '('}{_fmt(lo)}, {_fmt(hi)}{']' if hi_in else ')'}"
                    f"{unit}")
        if lo == 0:
            what = "a non-negative number" if lo_in else "a positive number"
            return what + (f" ({unit[1:]})" if unit else "")
        return "a number" + (f" ({unit[1:]})" if unit else "")
    if types == ["boolean"]:
        return "true or false"
    if types == ["string"]:
        return "a string"
    return "a valid value"


def _below_text(s: dict) -> str:
    """Expected text when a number is below its lower bound."""
    lo, lo_in, hi, _ = _bounds(s)
    if "x-expected" in s or hi is None:
        return _base_text(s)
    what = ("a non-negative number" if lo_in else "a positive number") if lo == 0 else \
        f"a number {'>=' if lo_in else '>'} {_fmt(lo)}"
    return f"{what} (accepted range {_base_text(s)[len('a number in '):]})"


def _unknown_keys(err) -> list[InputError]:
    s, inst = err.schema, err.instance
    allowed = list(s.get("properties", {}))
    patterns = list(s.get("patternProperties", {}))
    where = field_of(err.absolute_path)
    out = []
    for key in inst:
        if key in allowed or any(re.search(p, key) for p in patterns):
            continue
        close = difflib.get_close_matches(str(key), allowed, n=1)
        out.append(InputError(_join(where, key), f"no unknown key (allowed in [{where or 'top level'}]: "
                              f"{', '.join(allowed)})", key,
                              f"did you mean '{close[0]}'?" if close else None))
    return out


def _problem(err) -> InputError:
    """One InputError for one jsonschema error (not ``required`` / ``additionalProperties``)."""
    s, kw, inst = err.schema, err.validator, err.instance
    where = field_of(err.absolute_path) or "config"
    expected = s.get(f"x-expected-{kw}")
    hint = s.get("x-hint")
    received = inst
    if kw == "type" and isinstance(inst, float) and not math.isfinite(inst):
        expected = "a finite number"
    elif kw in ("minimum", "exclusiveMinimum"):
        expected = expected or _below_text(s)
    elif kw in ("maximum", "exclusiveMaximum"):
        hint = hint or s.get("x-hint-above")
    elif kw == "enum":
        expected = expected or f"one of {list(err.validator_value)}"
    elif kw in ("oneOf", "anyOf") and isinstance(inst, dict):
        keys = {k for branch in err.validator_value for k in branch.get("required", ())}
        received = sorted(k for k in inst if k in keys) or MISSING
    elif kw == "maxItems":
        received = f"{len(inst)} items"
    return InputError(where, expected or _base_text(s), received, hint)


def _path_key(err) -> tuple:
    return tuple((0, p) if isinstance(p, int) else (1, str(p)) for p in err.absolute_path)


def structural_problems(raw: Any) -> tuple[list[InputError], set]:
    """Every structural problem of a raw config, and the top-level sections that have one.

    Returns
    -------
    problems : list of InputError
        Sorted by the path of the offending value (stable: ties keep the schema's order, e.g.
        the required sections in the order model, uncertainty, trajectory, disturbance, gains).
    bad_sections : set of str
        The first segment of each problem's field (a section name, or ``config`` for the whole).
    """
    problems: list[InputError] = []
    seen_required: set = set()
    for err in sorted(_validator().iter_errors(raw), key=_path_key):
        path = tuple(err.absolute_path)
        if err.validator == "additionalProperties":
            problems += _unknown_keys(err)
        elif err.validator == "required":
            if path in seen_required:         # jsonschema yields one error per missing key
                continue
            seen_required.add(path)
            problems += [InputError(_join(field_of(path), k), "a value (required field)", MISSING)
                         for k in err.validator_value if k not in err.instance]
        else:
            problems.append(_problem(err))
    return problems, {re.split(r"[.\[]", p.field, maxsplit=1)[0] for p in problems}
