"""Colour classes: what a pixel's colour means (paper section 2.2).

A palette is read from YAML.  It names an ``obstacle`` class (black), a
``robot`` class (blue) and up to 8 puck colours, each as one or more HSV
ranges in OpenCV's convention (H 0-179, S and V 0-255), with its own erosion
radius and minimum blob area.  Radii and areas are given for the palette's
``reference_size`` and scale with the image::

    format: cachecons-palette/1
    name: srv1
    reference_size: [160, 120]
    obstacle: {hsv: [[[0, 0, 0], [179, 255, 50]]], erode_px: 0, min_area_px: 0}
    robot:    {hsv: [[[100, 150, 40], [125, 255, 255]]], erode_px: 0, min_area_px: 6}
    pucks:
      - {name: red, hsv: [[[0, 90, 90], [8, 255, 255]], [[170, 90, 90], [179, 255, 255]]],
         erode_px: 0, min_area_px: 1, display_bgr: [40, 40, 220]}
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, ClassVar

import yaml
from pydantic import BeforeValidator, Field, field_validator

from visionmap import labels as L
from visionmap.errors import InputError
from visionmap.schema import SayKind, Schema, parse
from visionmap.suggest import did_you_mean
from visionmap.textfile import read_yaml_file


class PaletteError(InputError):
    """A palette file is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class ColourClass:
    """One colour class.

    Attributes
    ----------
    name : str
    label : int
        The label its pixels get (``labels.OBSTACLE``, ``labels.ROBOT`` or a puck label).
    hsv_ranges : tuple of ((h, s, v), (h, s, v))
        Inclusive lower and upper bounds; a pixel in any range belongs to the class.
    erode_px : int
        Erosion radius at the reference size (0: no erosion).
    min_area_px : float
        Smaller connected components are dropped, at the reference size.
    display_bgr : (int, int, int)
        Colour used to draw the class.
    """

    name: str
    label: int
    hsv_ranges: tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]
    erode_px: int = 0
    min_area_px: float = 0.0
    display_bgr: tuple[int, int, int] = (128, 128, 128)


@dataclass(frozen=True)
class Palette:
    """The colour classes of one camera setup.

    Attributes
    ----------
    name : str
    reference_size : (int, int)
    obstacle, robot : ColourClass
    pucks : tuple of ColourClass
        Puck colours in index order; colour ``k`` has label ``PUCK_BASE + k``.
    """

    name: str
    reference_size: tuple[int, int]
    obstacle: ColourClass
    robot: ColourClass
    pucks: tuple[ColourClass, ...]

    @cached_property
    def colours(self) -> tuple[str, ...]:
        """Puck colour names in index order."""
        return tuple(c.name for c in self.pucks)

    def colour_index(self, name: str) -> int:
        """Index of puck colour ``name``; unknown names raise with a suggestion."""
        for k, c in enumerate(self.pucks):
            if c.name == name:
                return k
        raise ValueError(
            f"unknown puck colour {name!r}, known: {list(self.colours)}"
            f"{did_you_mean(name, self.colours)}"
        )

    def classes(self) -> tuple[ColourClass, ...]:
        """All classes in order of precedence: pucks, then robot, then obstacle."""
        return (*self.pucks, self.robot, self.obstacle)

    def scale(self, image_size: tuple[int, int]) -> tuple[float, float]:
        """``(linear, area)`` scale factors from the reference size to ``image_size``."""
        s = image_size[0] / self.reference_size[0]
        return s, s * s

    def with_colours(self, n: int) -> Palette:
        """The same palette restricted to its first ``n`` puck colours."""
        if not 1 <= n <= len(self.pucks):
            raise ValueError(f"n must be in 1..{len(self.pucks)}, got {n}")
        return Palette(self.name, self.reference_size, self.obstacle, self.robot, self.pucks[:n])


HSV_MAX = (179, 255, 255)
"""The top of each HSV channel, in OpenCV's convention."""
REFERENCE_SIZE_MAX = 16384
"""The largest ``reference_size`` side, in pixels."""

HsvRange = tuple[tuple[int, int, int], tuple[int, int, int]]


def _ints(value: object, n: int) -> bool:
    """Whether ``value`` is a list of ``n`` integers (booleans are not)."""
    return (
        isinstance(value, list)
        and len(value) == n
        and all(isinstance(x, int) and not isinstance(x, bool) for x in value)
    )


def _hsv_range(r: Any) -> HsvRange:
    """One ``[[h, s, v], [h, s, v]]`` range, low to high in every channel."""
    if not (isinstance(r, list) and len(r) == 2 and all(_ints(b, 3) for b in r)):
        raise ValueError(f"must be [[h, s, v], [h, s, v]] of integers, got {r!r}")
    lo, hi = (tuple(b) for b in r)
    for j, (a, b, top) in enumerate(zip(lo, hi, HSV_MAX, strict=True)):
        if not (0 <= a <= b <= top):
            raise ValueError(
                f"channel {'hsv'[j]} must satisfy 0 <= low <= high <= {top}, got {a}..{b}"
            )
    return lo, hi  # type: ignore[return-value]


class _ClassEntry(Schema):
    """A colour class in a palette file: ``obstacle``, ``robot`` or one of ``pucks``."""

    say_kind: ClassVar[SayKind] = "always"

    name: str = ""
    """The class's name (a puck colour's is required); empty when not given."""
    hsv: list[Annotated[HsvRange, BeforeValidator(_hsv_range)]]
    erode_px: int = Field(0, ge=0, le=5)
    min_area_px: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    display_bgr: tuple[int, int, int] = (128, 128, 128)

    @field_validator("hsv", mode="before")
    @classmethod
    def _ranges(cls, value: Any) -> Any:
        if not isinstance(value, list) or not value:
            raise ValueError("must be a list of [[h, s, v], [h, s, v]] ranges")
        return value

    @field_validator("name")
    @classmethod
    def _named(cls, value: str) -> str:
        if not value:  # a default is not validated: this is a name given empty
            raise ValueError("must be a non-empty string")
        return value

    @field_validator("display_bgr", mode="before")
    @classmethod
    def _bgr(cls, value: Any) -> tuple[int, ...]:
        if not _ints(value, 3) or not all(0 <= x <= 255 for x in value):
            raise ValueError("must be [b, g, r] in 0..255")
        return tuple(value)

    def colour_class(self, label: int, name: str) -> ColourClass:
        return ColourClass(
            self.name or name,
            label,
            tuple(self.hsv),
            self.erode_px,
            self.min_area_px,
            self.display_bgr,
        )


class PaletteFile(Schema):
    """The schema of a palette YAML file (the module docstring shows one)."""

    say_kind: ClassVar[SayKind] = "always"

    format: str | None = None
    name: str | None = None
    """The palette's name; the file's stem by default."""
    description: str = ""
    reference_size: tuple[int, int] = (160, 120)
    obstacle: _ClassEntry
    robot: _ClassEntry
    pucks: list[_ClassEntry]

    @field_validator("reference_size", mode="before")
    @classmethod
    def _size(cls, value: Any) -> tuple[int, ...]:
        if not _ints(value, 2) or min(value) <= 0 or max(value) > REFERENCE_SIZE_MAX:
            raise ValueError(f"must be [width, height] > 0 in pixels, got {value!r}")
        return tuple(value)

    @field_validator("pucks", mode="before")
    @classmethod
    def _colours(cls, value: Any) -> Any:
        if not isinstance(value, list) or not 1 <= len(value) <= L.MAX_PUCK_COLOURS:
            raise ValueError(f"must be a list of 1..{L.MAX_PUCK_COLOURS} colours")
        return value

    @field_validator("pucks")
    @classmethod
    def _unique(cls, value: list[_ClassEntry]) -> list[_ClassEntry]:
        names = [c.name for c in value if c.name]
        if len(set(names)) != len(names):
            raise ValueError(f"colour names must be unique, got {names}")
        return value


def palette_from_dict(d: object, *, source: str = "<dict>") -> Palette:
    """Build a palette from parsed YAML; errors name ``source`` and the field."""
    if not isinstance(d, dict):
        raise PaletteError(
            f"{source}: must be a mapping with keys {sorted(PaletteFile.model_fields)}"
        )
    f = parse(PaletteFile, d, error=PaletteError, source=source)
    for k, c in enumerate(f.pucks):
        if not c.name:
            raise PaletteError(f"{source}: pucks[{k}].name: missing")
    return Palette(
        name=Path(source).stem if f.name is None else f.name,
        reference_size=f.reference_size,
        obstacle=f.obstacle.colour_class(L.OBSTACLE, "obstacle"),
        robot=f.robot.colour_class(L.ROBOT, "robot"),
        pucks=tuple(c.colour_class(L.puck_label(k), "") for k, c in enumerate(f.pucks)),
    )


def load_palette(path: str | Path) -> Palette:
    """Read a palette YAML file.

    Raises
    ------
    PaletteError
        Naming the file and the field.
    """
    d = read_yaml_file(path, what="a palette", error=PaletteError, loader=_StrictLoader)
    return palette_from_dict(d, source=str(Path(path)))


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping."""

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict:  # type: ignore[override]
        first_line: dict[object, int] = {}
        for key_node, _ in node.value:  # type: ignore[attr-defined]
            key = self.construct_object(key_node, deep=deep)  # type: ignore[no-untyped-call]
            line = key_node.start_mark.line + 1
            try:
                if key in first_line:
                    raise yaml.constructor.ConstructorError(
                        None,
                        None,
                        f"duplicate key {key!r} (lines {first_line[key]} and {line})",
                        key_node.start_mark,
                    )
                first_line[key] = line
            except TypeError:  # an unhashable key: SafeLoader says so below
                break
        return super().construct_mapping(node, deep=deep)  # type: ignore[no-untyped-call]


def builtin_palette_path(name: str) -> Path:
    """Path of a palette shipped in ``calib_data/palettes`` (``"srv1"`` or ``"sim"``)."""
    import calib_data

    p = Path(calib_data.__file__).parent / "palettes" / f"{name}.yaml"
    if not p.is_file():
        raise ValueError(f"no built-in palette {name!r} (looked for {p})")
    return p
