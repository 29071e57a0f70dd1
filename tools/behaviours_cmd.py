"""``cachecons behaviours``: every registered behaviour and its parameters.

Built-in and plugin behaviours alike, with each parameter's type, default and
the description from its params class's docstring (numpydoc ``Attributes``)::

    cachecons behaviours            # all of them
    cachecons behaviours cachecons  # one
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from typing import Any

_FIELD_LINE = re.compile(r"^    (?P<names>[A-Za-z_][\w, ]*?) : (?P<type>.+)$")


def attribute_docs(cls: type) -> dict[str, str]:
    """Each attribute's description from a numpydoc ``Attributes`` section of ``cls``."""
    lines = (cls.__doc__ or "").splitlines()
    docs: dict[str, str] = {}
    names: list[str] = []
    for line in lines:
        m = _FIELD_LINE.match(line)
        if m:
            names = [n.strip() for n in m["names"].split(",")]
            for n in names:
                docs[n] = m["type"].strip()
        elif line.startswith("        ") and names:
            for n in names:
                docs[n] += (" - " if "- " not in docs[n] else " ") + line.strip()
        elif not line.strip().startswith("---"):
            names = []
    return docs


def describe(name: str) -> str:
    """The text block for behaviour ``name``: its summary and parameter table."""
    from behaviours import get_behaviour

    cls = get_behaviour(name)
    summary = (cls.__doc__ or "").strip().splitlines()
    out = [f"{name}: {summary[0] if summary else cls.__name__}"]
    params = getattr(cls, "Params", None)
    if params is None or not dataclasses.is_dataclass(params):
        return "\n".join([*out, "  (no parameters)"])
    docs = attribute_docs(params)
    rows = []
    for f in dataclasses.fields(params):
        default: Any = (
            f.default
            if f.default is not dataclasses.MISSING
            else f.default_factory()  # type: ignore[misc]
            if f.default_factory is not dataclasses.MISSING
            else "(required)"
        )
        rows.append((f.name, repr(default), docs.get(f.name, "")))
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    out += [f"  {n:<{w0}}  {d:<{w1}}  {t}".rstrip() for n, d, t in rows]
    return "\n".join(out)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "behaviours",
        help="list the registered behaviours and their parameters (behaviour.params)",
    )
    p.add_argument("name", nargs="?", help="one behaviour (default: all)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from behaviours import BEHAVIOURS

    names = [args.name] if args.name else BEHAVIOURS.names()
    print("\n\n".join(describe(n) for n in names))
    return 0
