"""The YAML schema layer: one pydantic model per file, one formatter of its errors.

Every YAML file the project reads is declared once as a :class:`Schema`
subclass (pydantic v2): its keys, their types, their ranges and their
defaults.  :func:`parse` validates plain data against it and turns pydantic's
``ValidationError`` into the project's one-line message, naming the file, the
YAML path, the range and, for an unknown key, the closest known one::

    my.yaml: robots.count: must be in 1..256, got 0
    my.yaml: pucks.colors: unknown key; did you mean 'colours'? (allowed: colours, count)

Types are strict, as YAML is easy to get wrong: a string is not a number,
a bool is not an int (an int is a float, and becomes one).  A range is stated
in the field (``Field(ge=1, le=256)``) and the message is made from it; a
:class:`Note` in the field's metadata adds what a value means ("0: off").
A check that a range cannot say is a validator raising ``ValueError``, whose
text follows the path.

This module lives at the bottom layer so that every package's files share it.
"""

from __future__ import annotations

import math
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, TypeVar

import annotated_types as at
from pydantic import BaseModel, ConfigDict, ValidationError
from pydantic.fields import FieldInfo

from visionmap.errors import InputError
from visionmap.suggest import did_you_mean

SayKind = Literal["never", "for a wrong type", "always"]


class Schema(BaseModel):
    """Base of every file's schema: frozen, strict types, no unknown keys."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    say_kind: ClassVar[SayKind] = "never"
    """Whether a message names the kind of number wanted with its range: ``"always"``
    (``must be an integer in 0..5, got 6``), ``"for a wrong type"`` (``must be a number
    > 0, got 'wide'``, but ``must be > 0, got -3.0``), or ``"never"`` (``must be in
    0..5, got 6``; ``must be int, got 'many'``, as the trial config always has)."""
    key_called: ClassVar[str] = "key"
    """What a message calls one of this model's keys (``unknown key``)."""
    kind_names: ClassVar[Mapping[type, str]] = {
        int: "an integer",
        float: "a number",
        str: "a string",
        bool: "true or false",
    }
    """How a message names the kind of value wanted (with ``say_kind``)."""


class PartError(ValueError):
    """A validator's error about a part of its value, which the message names.

    ``PartError(("seed",), "set by the sweep")`` raised while validating ``grid``
    reads ``grid.seed: set by the sweep``.
    """

    def __init__(self, loc: Sequence[str | int], message: str) -> None:
        super().__init__(message)
        self.loc = tuple(loc)


@dataclass(frozen=True)
class Note:
    """What a field's value means, added to its range in messages (``Note("0: off")``)."""

    text: str


M = TypeVar("M", bound=BaseModel)

_TYPE_NAMES = {
    "int_type": "int",
    "int_parsing": "int",
    "int_from_float": "int",
    "float_type": "float",
    "float_parsing": "float",
    "bool_type": "bool",
    "bool_parsing": "bool",
    "string_type": "str",
    "dict_type": "a mapping",
    "model_type": "a mapping",
    "model_attributes_type": "a mapping",
    "dataclass_type": "a mapping",
    "list_type": "a list",
    "tuple_type": "a list",
    "finite_number": "a finite number",
}
_RANGE_TYPES = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}


def yaml_path(loc: Sequence[str | int], prefix: str = "") -> str:
    """A pydantic location as a YAML path: ``('robots', 0, 'port')`` is ``robots[0].port``.

    Examples
    --------
    >>> yaml_path(("pucks", "count"))
    'pucks.count'
    >>> yaml_path((0, "hsv", 1), prefix="pucks")
    'pucks[0].hsv[1]'
    """
    out = prefix
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out = f"{out}.{part}" if out else str(part)
    return out


def _unwrap(tp: Any) -> Any:
    """``tp`` without ``Annotated`` and ``None`` (``float | None`` is ``float``)."""
    while True:
        if typing.get_origin(tp) is typing.Annotated:
            tp = typing.get_args(tp)[0]
            continue
        if typing.get_origin(tp) in (typing.Union, types.UnionType):
            rest = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(rest) == 1:
                tp = rest[0]
                continue
        return tp


def _walk(model: type[BaseModel], loc: Sequence[str | int]) -> tuple[FieldInfo | None, Any]:
    """The field (if the last step is one) and the type at ``loc`` inside ``model``."""
    tp: Any = model
    field: FieldInfo | None = None
    for part in loc:
        tp = _unwrap(tp)
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel) and isinstance(part, str):
            field = tp.model_fields.get(part)
            if field is None:
                return None, None
            tp = field.annotation
            continue
        field = None
        if origin in (list, Sequence) and args and isinstance(part, int):
            tp = args[0]
        elif origin is tuple and args and isinstance(part, int):
            tp = (
                args[0]
                if (len(args) == 2 and args[1] is Ellipsis)
                else args[min(part, len(args) - 1)]
            )
        elif origin in (dict, Mapping) and len(args) == 2:
            tp = args[1]
        else:
            return None, None
    return field, tp


def _number(value: Any) -> str:
    if value == math.pi:
        return "pi"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _metadata(field: FieldInfo | None) -> list[Any]:
    """A field's constraints and notes, with those inside its type (``Annotated[...] | None``)."""
    if field is None:
        return []
    out = list(field.metadata)
    todo = [field.annotation]
    while todo:
        tp = todo.pop()
        if typing.get_origin(tp) is typing.Annotated:
            for m in typing.get_args(tp)[1:]:
                out.extend(m.metadata if isinstance(m, FieldInfo) else [m])
            todo.append(typing.get_args(tp)[0])
        elif typing.get_origin(tp) in (typing.Union, types.UnionType):
            todo.extend(typing.get_args(tp))
    return out


def describe_range(field: FieldInfo | None, tp: Any = float) -> str:
    """The allowed values of a numeric field, as messages say them: ``in 1..256``, ``> 0``.

    Examples
    --------
    >>> from pydantic import Field
    >>> describe_range(Field(gt=0, le=16), float)
    'in (0, 16]'
    >>> describe_range(Field(ge=1, le=256), int)
    'in 1..256'
    >>> describe_range(Field(ge=0), int)
    '>= 0'
    """
    bounds: dict[str, Any] = {}
    note = ""
    for m in _metadata(field):
        for kind in (at.Gt, at.Ge, at.Lt, at.Le):
            if isinstance(m, kind):
                bounds[kind.__name__.lower()] = getattr(m, kind.__name__.lower())
        if isinstance(m, Note):
            note = f" ({m.text})"
    lo = (
        ("gt", bounds["gt"]) if "gt" in bounds else ("ge", bounds["ge"]) if "ge" in bounds else None
    )
    hi = (
        ("lt", bounds["lt"]) if "lt" in bounds else ("le", bounds["le"]) if "le" in bounds else None
    )
    if lo and hi:
        if _unwrap(tp) is int and lo[0] == "ge" and hi[0] == "le":
            text = f"in {lo[1]}..{hi[1]}"
        else:
            left = "(" if lo[0] == "gt" else "["
            right = ")" if hi[0] == "lt" else "]"
            text = f"in {left}{_number(lo[1])}, {_number(hi[1])}{right}"
    elif lo or hi:
        kind, value = lo or hi  # type: ignore[misc]
        text = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}[kind] + f" {_number(value)}"
    else:
        text = "in range"
    return text + note


def check_range(name: str, value: Any, bounds: FieldInfo, kind: type = float) -> Any:
    """``value`` if it is a finite number (an int for ``kind=int``) within ``bounds``; else
    ``ValueError`` saying ``name must be <range>, got <value>``.

    For a library constructor that takes a value a schema also reads: the range is one
    ``Field(...)`` constant, which the schema's field puts in its ``Annotated`` metadata
    and the constructor checks with this.

    Examples
    --------
    >>> from pydantic import Field
    >>> RUN_S = Field(ge=0.01, le=2.55)
    >>> check_range("run_s", 0.075, RUN_S)
    0.075
    >>> check_range("run_s", 0.0, RUN_S)
    Traceback (most recent call last):
    ...
    ValueError: run_s must be in [0.01, 2.55], got 0.0
    """
    ok = (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and (kind is not int or isinstance(value, int))
        and math.isfinite(value)
    )
    for m in _metadata(bounds) if ok else ():
        if (
            (isinstance(m, at.Gt) and not value > m.gt)
            or (isinstance(m, at.Ge) and not value >= m.ge)
            or (isinstance(m, at.Lt) and not value < m.lt)
            or (isinstance(m, at.Le) and not value <= m.le)
        ):
            ok = False
    if not ok:
        raise ValueError(f"{name} must be {describe_range(bounds, kind)}, got {value!r}")
    return value


def _allowed_keys(model: type[BaseModel], loc: Sequence[str | int]) -> list[str]:
    _, tp = _walk(model, loc)
    tp = _unwrap(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return list(tp.model_fields)
    return []


def _shown(value: Any, tp: Any) -> str:
    """``value`` as a message shows it: a number for a float field as the float it becomes."""
    if _unwrap(tp) is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    return repr(value)


def first_error(error: ValidationError) -> Any:
    """The problem of ``error`` that :func:`format_error` reports: an unknown key, else the
    first (pydantic's ``ErrorDetails``; its ``loc`` is where in the data it is)."""
    errors = error.errors(include_url=False)
    return next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])


def format_error(
    error: ValidationError, model: type[BaseModel], *, source: str | None = None, prefix: str = ""
) -> str:
    """The one-line message of ``error`` (its first problem), as :func:`parse` raises it.

    An unknown key comes first: it is most often a misspelt one, which would
    otherwise show as a missing or defaulted key elsewhere.

    ``source`` is the file (or what stands for it) and ``prefix`` the YAML path of
    ``model``'s data inside it (``platform.params``), both optional.
    """
    e = first_error(error)
    loc, kind, value = tuple(e["loc"]), e["type"], e.get("input")
    part = e.get("ctx", {}).get("error")
    if isinstance(part, PartError):
        loc += part.loc
    field, tp = _walk(model, loc)
    path = yaml_path(loc, prefix)
    parent = _unwrap(_walk(model, loc[:-1])[1]) if loc else model
    style = getattr(parent, "say_kind", "never") if field is not None else "never"
    kinds = getattr(parent, "kind_names", Schema.kind_names)
    if _unwrap(tp) in kinds and (
        (style != "never" and kind in _TYPE_NAMES) or (style == "always" and kind in _RANGE_TYPES)
    ):
        what = kinds[_unwrap(tp)]
        if _unwrap(tp) in (int, float) and describe_range(field, tp) != "in range":
            what += f" {describe_range(field, tp)}"
        shown = _shown(value, tp) if kind in _RANGE_TYPES else repr(value)
        text = f"must be {what}, got {shown}"
    elif kind == "extra_forbidden":
        allowed = _allowed_keys(model, loc[:-1])
        key = str(loc[-1])
        text = (
            f"unknown {getattr(parent, 'key_called', 'key')}{did_you_mean(key, allowed)} "
            f"(allowed: {', '.join(sorted(allowed))})"
        )
    elif kind == "missing":
        text = f"required ({field.description})" if field and field.description else "missing"
    elif kind in _RANGE_TYPES:
        text = f"must be {describe_range(field, tp)}, got {_shown(value, tp)}"
    elif kind == "literal_error":
        allowed = [str(a) for a in typing.get_args(_unwrap(tp))]
        one_of = f"{allowed[0]!r}" if len(allowed) == 1 else f"one of {', '.join(allowed)}"
        text = f"must be {one_of}, got {value!r}{did_you_mean(value, allowed)}"
    elif kind in ("value_error", "assertion_error"):
        text = str(e.get("ctx", {}).get("error", e["msg"]))
    elif kind in _TYPE_NAMES:
        want = _TYPE_NAMES[kind]
        if want == "float" and isinstance(value, float) and not math.isfinite(value):
            want = "a finite number"
        text = f"must be {want}, got {value!r}"
    else:
        text = f"{e['msg'][:1].lower()}{e['msg'][1:]}, got {value!r}"
    where = f"{path}: " if path else ""
    return f"{source}: {where}{text}" if source else f"{where}{text}"


def parse(
    model: type[M],
    data: Any,
    *,
    error: type[InputError] = InputError,
    source: str | None = None,
    prefix: str = "",
    context: Mapping[str, Any] | None = None,
) -> M:
    """``data`` (from ``yaml.safe_load``) validated as ``model``; bad data raises ``error``.

    ``context`` is given to the validators (``info.context``): the folder that the
    file's relative paths are relative to, say.

    Examples
    --------
    >>> from pydantic import Field
    >>> class Robots(Schema):
    ...     count: int = Field(4, ge=1, le=256)
    >>> parse(Robots, {"count": 8}).count
    8
    >>> parse(Robots, {"count": 0}, prefix="robots")
    Traceback (most recent call last):
    ...
    visionmap.errors.InputError: robots.count: must be in 1..256, got 0
    >>> parse(Robots, {"cuont": 3}, source="my.yaml", prefix="robots")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    visionmap.errors.InputError: my.yaml: robots.cuont: unknown key; did you mean 'count'? ...
    """
    try:
        return model.model_validate(data, context=context)
    except ValidationError as e:
        raise error(format_error(e, model, source=source, prefix=prefix)) from None


__all__ = [
    "Note",
    "PartError",
    "SayKind",
    "Schema",
    "check_range",
    "describe_range",
    "first_error",
    "format_error",
    "parse",
    "yaml_path",
]
