"""One "did you mean" for every unknown name: config keys, plugins, colours."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(name: object, known: Iterable[str]) -> str:
    """The hint to append to an error about an unknown ``name``.

    Returns ``"; did you mean 'x'?"`` for the closest of ``known``, or ``""``
    when none is close (or ``name`` is not a string).

    Examples
    --------
    >>> did_you_mean("cachecon", ["bhd", "cachecons", "probseek"])
    "; did you mean 'cachecons'?"
    >>> did_you_mean("zzz", ["bhd"])
    ''
    """
    if not isinstance(name, str):
        return ""
    hint = difflib.get_close_matches(name, list(known), n=1)
    return f"; did you mean {hint[0]!r}?" if hint else ""
