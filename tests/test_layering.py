"""The import rules of docs/design/layout.md, read from every module's imports.

Each module of the project belongs to one room (a package, or one of the
``tools`` command packages); a room may import only the rooms listed for it.
Imports inside functions count too: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("visionmap", "behaviours", "platforms", "tools", "calib_data")

TOOLS_CORE = {"tools.config", "tools.metrics", "tools.rundir", "tools.snapshot", "tools.steploop"}
"""The trial's own modules, which every command may use."""

ALLOWED: dict[str, set[str]] = {
    "calib_data": set(),
    "visionmap": {"calib_data"},
    "behaviours": {"visionmap"},
    "platforms": {"visionmap", "behaviours"},
    "platforms.pybullet_sim": {"platforms", "visionmap", "behaviours", "calib_data"},
    "platforms.srv1": {"platforms", "visionmap", "behaviours", "calib_data"},
    # the emulator stands in for the robots with the simulator's world
    "platforms.srv1.emulator": {
        "platforms",
        "platforms.srv1",
        "platforms.pybullet_sim",
        "visionmap",
        "behaviours",
        "calib_data",
    },
    **{m: TOOLS_CORE | {"platforms", "visionmap", "behaviours"} for m in TOOLS_CORE},
    # the trial writes the viewer's trace
    "tools.trial": TOOLS_CORE | {"tools.viewer", "platforms", "visionmap", "behaviours"},
    "tools.viewer": TOOLS_CORE | {"platforms", "platforms.pybullet_sim", "visionmap", "behaviours"},
    "tools.experiments": TOOLS_CORE | {"tools.trial", "platforms", "visionmap", "behaviours"},
    "tools.rl": TOOLS_CORE | {"tools.trial", "platforms", "visionmap", "behaviours"},
    "tools.calibration": TOOLS_CORE
    | {"platforms", "platforms.pybullet_sim", "visionmap", "behaviours", "calib_data"},
    "tools.behaviours_cmd": {"behaviours", "visionmap"},
    "tools.srv1_emulator": {"platforms.srv1.emulator"},
    "tools.cli": {"*"},
}
"""Room -> the rooms it may import (its own modules always)."""


def room(module: str) -> str:
    """The room of a dotted module name (``tools.experiments.report.data`` ->
    ``tools.experiments``)."""
    parts = module.split(".")
    if parts[0] == "tools":
        return ".".join(parts[:2])  # a command package, or one module of the trial's own
    if parts[0] == "platforms" and len(parts) > 1 and parts[1] in ("pybullet_sim", "srv1"):
        if parts[1] == "srv1" and len(parts) > 2 and parts[2] == "emulator":
            return "platforms.srv1.emulator"
        return ".".join(parts[:2])
    if parts[0] == "platforms":
        return "platforms"
    return parts[0]


def imported(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, module) of every absolute import of the project's packages; ``from
    tools import rundir`` counts as ``tools.rundir``."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module in ("tools", "platforms"):
                out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, node.module))
    return [(line, m) for line, m in out if m.split(".")[0] in PACKAGES]


def project_modules() -> list[tuple[str, Path]]:
    mods = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            name = ".".join(rel.parts).removesuffix(".__init__")
            mods.append((name, path))
    return mods


def test_every_room_has_its_rules():
    rooms = {room(name) for name, _ in project_modules()} - {"tools"}
    assert rooms <= set(ALLOWED), f"rooms without import rules: {sorted(rooms - set(ALLOWED))}"


@pytest.mark.parametrize(("name", "path"), project_modules(), ids=lambda v: str(v))
def test_imports_keep_to_the_layout(name: str, path: Path):
    here = room(name)
    allowed = ALLOWED.get(here, set())
    bad = [
        f"{path.relative_to(ROOT)}:{line}: {here} imports {m} ({room(m)})"
        for line, m in imported(ast.parse(path.read_text(encoding="utf-8")))
        if room(m) != here and "*" not in allowed and room(m) not in allowed and room(m) != "tools"
    ]
    assert not bad, "\n".join(bad)


def test_the_rule_catches_an_upward_import():
    tree = ast.parse("def f():\n    from tools.trial import run_trial\n")
    ((line, m),) = imported(tree)
    assert (line, room(m)) == (2, "tools.trial")
    assert room(m) not in ALLOWED["visionmap"]
