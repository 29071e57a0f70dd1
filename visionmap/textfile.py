"""Reading an input file's text, or its YAML, with errors that name the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from visionmap.errors import InputError


def read_utf8(path: Path, *, error: type[InputError] = InputError) -> str:
    """A file's text, UTF-8 (a byte-order mark is allowed).

    Raises
    ------
    InputError
        Of the class ``error``, naming the file, the line and the byte, for bytes
        that are not UTF-8.
    """
    data = path.read_bytes()
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise error(
            f"{path}: line {line}: not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start})"
        ) from None


def read_yaml_file(
    path: str | Path,
    *,
    what: str,
    error: type[InputError] = InputError,
    loader: type[yaml.SafeLoader] = yaml.SafeLoader,
) -> Any:
    """The data of a YAML file (``what`` it holds, for the message: ``a palette``),
    read with ``loader`` (a ``SafeLoader``: no Python objects).

    Raises
    ------
    InputError
        Of the class ``error``, naming the file: missing, a directory, not UTF-8
        text (:func:`read_utf8`) or not valid YAML.
    """
    p = Path(path)
    if not p.is_file():
        raise error(f"{p}: " + (f"is a directory, not {what}" if p.is_dir() else "no such file"))
    text = read_utf8(p, error=error)
    try:
        return yaml.load(text, Loader=loader)
    except (yaml.YAMLError, RecursionError) as e:
        raise error(f"{p}: not valid YAML: {e}") from None
