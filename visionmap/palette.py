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

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import yaml

from visionmap import labels as L
from visionmap.errors import InputError
from visionmap.suggest import did_you_mean
from visionmap.textfile import read_utf8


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


_CLASS_KEYS = {"hsv", "erode_px", "min_area_px", "display_bgr", "name"}
_TOP_KEYS = {"format", "name", "description", "reference_size", "obstacle", "robot", "pucks"}


def _unknown(path: str, where: str, key: str, allowed: set[str]) -> PaletteError:
    return PaletteError(
        f"{path}: {where}{key}: unknown key{did_you_mean(key, sorted(allowed))} "
        f"(allowed: {sorted(allowed)})"
    )


def _ints(value: object, n: int) -> bool:
    """Whether ``value`` is a list of ``n`` integers (booleans are not)."""
    return (
        isinstance(value, list)
        and len(value) == n
        and all(isinstance(x, int) and not isinstance(x, bool) for x in value)
    )


def _parse_class(path: str, where: str, d: object, label: int, name: str | None) -> ColourClass:
    if not isinstance(d, dict):
        raise PaletteError(f"{path}: {where}: must be a mapping with keys {sorted(_CLASS_KEYS)}")
    for k in d:
        if k not in _CLASS_KEYS:
            raise _unknown(path, f"{where}.", k, _CLASS_KEYS)
    nm = d.get("name", name)
    if not isinstance(nm, str) or not nm:
        raise PaletteError(f"{path}: {where}.name: must be a non-empty string")
    ranges = d.get("hsv")
    if not isinstance(ranges, list) or not ranges:
        raise PaletteError(f"{path}: {where}.hsv: must be a list of [[h, s, v], [h, s, v]] ranges")
    out = []
    for i, r in enumerate(ranges):
        if not (isinstance(r, list) and len(r) == 2 and all(_ints(b, 3) for b in r)):
            raise PaletteError(
                f"{path}: {where}.hsv[{i}]: must be [[h, s, v], [h, s, v]] of integers, got {r!r}"
            )
        lo, hi = (tuple(b) for b in r)
        for j, (a, b, top) in enumerate(zip(lo, hi, (179, 255, 255), strict=True)):
            if not (0 <= a <= b <= top):
                raise PaletteError(
                    f"{path}: {where}.hsv[{i}]: channel {'hsv'[j]} must satisfy "
                    f"0 <= low <= high <= {top}, got {a}..{b}"
                )
        out.append((lo, hi))
    erode = d.get("erode_px", 0)
    if not _ints([erode], 1) or not 0 <= erode <= 5:
        raise PaletteError(f"{path}: {where}.erode_px: must be an integer in 0..5, got {erode!r}")
    area = d.get("min_area_px", 0)
    if (
        not isinstance(area, int | float)
        or isinstance(area, bool)
        or not math.isfinite(area)
        or area < 0
    ):
        raise PaletteError(f"{path}: {where}.min_area_px: must be a number >= 0, got {area!r}")
    disp = d.get("display_bgr", [128, 128, 128])
    if not _ints(disp, 3) or not all(0 <= x <= 255 for x in disp):
        raise PaletteError(f"{path}: {where}.display_bgr: must be [b, g, r] in 0..255")
    disp_t = tuple(disp)
    return ColourClass(nm, label, tuple(out), erode, float(area), disp_t)  # type: ignore[arg-type]


def palette_from_dict(d: object, *, source: str = "<dict>") -> Palette:
    """Build a palette from parsed YAML; errors name ``source`` and the field."""
    if not isinstance(d, dict):
        raise PaletteError(f"{source}: must be a mapping with keys {sorted(_TOP_KEYS)}")
    for k in d:
        if k not in _TOP_KEYS:
            raise _unknown(source, "", k, _TOP_KEYS)
    for k in ("obstacle", "robot", "pucks"):
        if k not in d:
            raise PaletteError(f"{source}: {k}: missing")
    ref = d.get("reference_size", [160, 120])
    if not _ints(ref, 2) or min(ref) <= 0 or max(ref) > 16384:
        raise PaletteError(
            f"{source}: reference_size: must be [width, height] > 0 in pixels, got {ref!r}"
        )
    ref_t = (ref[0], ref[1])
    name = d.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise PaletteError(f"{source}: name: must be a string, got {name!r}")
    pucks = d["pucks"]
    if not isinstance(pucks, list) or not 1 <= len(pucks) <= L.MAX_PUCK_COLOURS:
        raise PaletteError(f"{source}: pucks: must be a list of 1..{L.MAX_PUCK_COLOURS} colours")
    pcs = tuple(
        _parse_class(source, f"pucks[{k}]", p, L.puck_label(k), None) for k, p in enumerate(pucks)
    )
    names = [c.name for c in pcs]
    if len(set(names)) != len(names):
        raise PaletteError(f"{source}: pucks: colour names must be unique, got {names}")
    return Palette(
        name=name,
        reference_size=ref_t,
        obstacle=_parse_class(source, "obstacle", d["obstacle"], L.OBSTACLE, "obstacle"),
        robot=_parse_class(source, "robot", d["robot"], L.ROBOT, "robot"),
        pucks=pcs,
    )


def load_palette(path: str | Path) -> Palette:
    """Read a palette YAML file.

    Raises
    ------
    PaletteError
        Naming the file and the field.
    """
    p = Path(path)
    if not p.is_file():
        raise PaletteError(
            f"{p}: " + ("is a directory, not a palette" if p.is_dir() else "no such file")
        )
    text = read_utf8(p, error=PaletteError)
    try:
        d = yaml.load(text, Loader=_StrictLoader)  # a SafeLoader: no Python objects
    except (yaml.YAMLError, RecursionError) as e:
        raise PaletteError(f"{p}: not valid YAML: {e}") from None
    return palette_from_dict(d, source=str(p))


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
