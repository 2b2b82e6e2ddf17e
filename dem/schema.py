"""One declarative config schema: fields written once, every problem reported at once.

The project's configs — the shearer scene (:mod:`dem.shearer.config`), the study file
(:mod:`studies.config`) and the confirmation loop's settings
(:class:`optimise.confirm.LoopSettings`) — are frozen pydantic dataclasses. Each field states
its type, default, allowed range and meaning (with its unit) once::

    barrel_ratio: StrictFloat = Field(0.50, gt=0.0, lt=1.0, description="Dg/Dy: barrel over vane diameter")

Values are checked strictly: a value must have the field's type, an integer is accepted for a
number, a boolean is not a number and a string is not a number. pydantic collects every problem
of a whole config; :func:`problems` writes each as ``dotted.path: what is allowed (got value)``,
e.g. ``drum.barrel_ratio: must lie in (0, 1) (got 1.2)`` or ``optimise.budgte: unknown key
(allowed: ...)``. Rules across fields (the drum's geometry, a study's budget against its design
of experiments) stay with the config they belong to and are written in the same form.
"""
from __future__ import annotations

import functools
import types
import typing
from collections.abc import Mapping
from typing import Any

from pydantic import ConfigDict, TypeAdapter, ValidationError

__all__ = ["CONFIG", "validate", "problems", "range_text", "field_table", "key_lines"]

#: pydantic settings of every config dataclass: unknown keys are errors, numbers are finite.
CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False)

_KIND = {"int": "an integer", "float": "a number", "str": "a string", "bool": "true or false",
         "list": "a list", "dict": "a table", "tuple": "a list"}
_TYPE_ERRORS = {
    "int_type": "int", "int_parsing": "int", "int_from_float": "int",
    "float_type": "float", "float_parsing": "float",
    "string_type": "str", "bool_type": "bool", "bool_parsing": "bool",
    "list_type": "list", "tuple_type": "tuple", "dict_type": "dict", "dataclass_type": "dict",
    "model_type": "dict", "model_attributes_type": "dict",
}
_BOUNDS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal")


@functools.lru_cache(maxsize=None)
def _adapter(schema: type) -> TypeAdapter:
    return TypeAdapter(schema)


def validate(schema: type, data: Mapping[str, Any]) -> tuple[Any, list[str]]:
    """``(instance, [])`` of ``schema`` built from the nested plain ``data``, or ``(None,
    problems)`` listing every problem (see :func:`problems`)."""
    try:
        return _adapter(schema).validate_python(data), []
    except ValidationError as exc:
        return None, problems(exc, schema)


def problems(exc: ValidationError, schema: type) -> list[str]:
    """Each error of ``exc`` (raised validating ``schema``) as ``path: message (got value)``."""
    return [_line(err, schema) for err in exc.errors(include_url=False)]


def path_text(loc: tuple) -> str:
    """``("optimise", "constraints", 0, "max")`` -> ``optimise.constraints[0].max``."""
    out = ""
    for part in loc:
        if part == "[key]":
            continue
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def range_text(info: Any) -> str:
    """The allowed range of a field from its bounds (``gt``/``ge``/``lt``/``le``): ``(0, 1]``,
    ``> 0``, ``≥ 2``; "" when it has none."""
    lo = hi = None
    lo_inc = hi_inc = False
    for m in getattr(info, "metadata", ()):
        for attr, inc, side in (("gt", False, "lo"), ("ge", True, "lo"), ("lt", False, "hi"), ("le", True, "hi")):
            v = getattr(m, attr, None)
            if v is not None:
                if side == "lo":
                    lo, lo_inc = v, inc
                else:
                    hi, hi_inc = v, inc
    if lo is not None and hi is not None:
        return f"{'[' if lo_inc else '('}{lo:g}, {hi:g}{']' if hi_inc else ')'}"
    if lo is not None:
        return f"{'≥' if lo_inc else '>'} {lo:g}"
    if hi is not None:
        return f"{'≤' if hi_inc else '<'} {hi:g}"
    return ""


def field_table(schema: type, prefix: str = "") -> list[dict[str, Any]]:
    """Every leaf field of ``schema`` (nested dataclasses flattened to dotted keys): key, type,
    default (None when ``required``), allowed range and doc, as written once in the schema."""
    rows: list[dict[str, Any]] = []
    for name, info in _fields(schema).items():
        tp = _leaf(info.annotation)
        if _fields(tp):
            rows += field_table(tp, f"{prefix}{name}.")
            continue
        required = info.is_required()
        default = None if required else info.get_default(call_default_factory=True)
        rows.append({"key": f"{prefix}{name}", "type": _type_name(info.annotation), "default": default,
                     "required": required,
                     "range": _choices(info.annotation) or range_text(info), "doc": info.description or ""})
    return rows


def key_lines(rows: list[dict[str, Any]], values: Mapping[str, Any] | None = None, grep: str = "") -> list[str]:
    """``rows`` of :func:`field_table` as aligned text lines (key, value, type, allowed range,
    meaning); ``values`` (by key) replace the defaults; ``grep`` keeps the rows whose key or
    meaning contains it."""
    rows = [r for r in rows if grep in r["key"] or grep in r["doc"]]
    width = max((len(r["key"]) for r in rows), default=3)
    label = "value" if values is not None else "default"
    out = [f"{'key':<{width}}  {label:<16} {'type':<6} {'allowed':<24} meaning"]
    for r in rows:
        value = repr(values[r["key"]] if values is not None else r["default"])
        if values is None and r["required"]:
            value = "(required)"
        out.append(f"{r['key']:<{width}}  {value:<16} {r['type']:<6} {r['range'] or '-':<24} {r['doc']}")
    return out


# --------------------------------------------------------------------------- internals


def _fields(tp: Any) -> dict[str, Any]:
    return getattr(tp, "__pydantic_fields__", None) or {}


def _leaf(tp: Any) -> Any:
    """The type inside ``Annotated[...]``/``X | None``."""
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if typing.get_origin(tp) in (typing.Union, types.UnionType) and len(args) == 1:
        return _leaf(args[0])
    return tp


def _type_name(tp: Any) -> str:
    tp = _leaf(tp)
    if typing.get_origin(tp) is typing.Literal:
        return "str"
    return getattr(tp, "__name__", str(tp))


def _choices(tp: Any) -> str:
    tp = _leaf(tp)
    if typing.get_origin(tp) is typing.Literal:
        return "one of " + ", ".join(str(a) for a in typing.get_args(tp))
    return ""


def _walk(schema: type, loc: tuple) -> tuple[Any, Any]:
    """(field info of ``loc``, the schema type that holds it), or (None, None)."""
    tp: Any = schema
    info = holder = None
    for part in loc:
        tp = _leaf(tp)
        origin = typing.get_origin(tp)
        if isinstance(part, int) and origin in (list, tuple):
            tp = typing.get_args(tp)[0] if typing.get_args(tp) else Any
            continue
        if origin is dict and typing.get_args(tp):
            tp = typing.get_args(tp)[1]
            info = None
            continue
        fields = _fields(tp)
        if part not in fields:
            return None, (tp if fields else None)
        holder, info, tp = tp, fields[part], fields[part].annotation
    return info, holder


def _got(value: Any, with_type: bool) -> str:
    if isinstance(value, (dict, list)) and len(repr(value)) > 80:
        return f" (got {type(value).__name__})"
    return f" (got {type(value).__name__} {value!r})" if with_type else f" (got {value!r})"


def _line(err: Mapping[str, Any], schema: type) -> str:
    loc = tuple(err["loc"])
    kind = err["type"]
    path = path_text(loc) or "(file)"
    value = err.get("input")
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        _, holder = _walk(schema, loc)
        allowed = ", ".join(_fields(holder)) if holder is not None else ""
        return f"{path}: unknown key" + (f" (allowed: {allowed})" if allowed else "")
    info, _ = _walk(schema, loc)
    if kind == "missing" or kind == "missing_argument":
        if info is not None and _fields(_leaf(info.annotation)):
            return f"{path}: required table missing"
        what = _KIND.get(_type_name(info.annotation), "") if info is not None else ""
        return f"{path}: required key missing" + (f" ({what})" if what else "")
    if kind in _TYPE_ERRORS:
        return f"{path}: must be {_KIND[_TYPE_ERRORS[kind]]}{_got(value, True)}"
    if kind == "finite_number":
        return f"{path}: must be a finite number{_got(value, False)}"
    if kind in _BOUNDS:
        text = range_text(info) if info is not None else ""
        if not text:  # a bound on an item of a list or table, not on a field
            text = range_text(types.SimpleNamespace(metadata=[types.SimpleNamespace(**err.get("ctx", {}))]))
        verb = "must lie in" if text[:1] in "([" else "must be"
        return f"{path}: {verb} {text}{_got(value, False)}"
    if kind == "literal_error":
        choices = _choices(info.annotation) if info is not None else ""
        return f"{path}: must be {choices or 'one of ' + str(err.get('ctx', {}).get('expected'))}{_got(value, False)}"
    if kind in ("too_short", "too_long"):
        ctx = err.get("ctx", {})
        n = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        return f"{path}: must have {'at least' if kind == 'too_short' else 'at most'} {n} item(s){_got(value, False)}"
    if kind in ("value_error", "assertion_error"):
        msg = str(err.get("ctx", {}).get("error", err["msg"]))
        return f"{path}: {msg}{_got(value, False)}"
    return f"{path}: {err['msg']}{_got(value, False)}"
