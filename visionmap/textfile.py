"""Reading the text of an input file, with the error that names where it is not text."""

from __future__ import annotations

from pathlib import Path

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
