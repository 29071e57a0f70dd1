"""The trial viewer: its trace, its server and exporter, and its page.

:mod:`tools.viewer.trace` records and reads back what the page replays;
:mod:`tools.viewer.server` is ``cachecons view``.  The page itself
(``index.html``, ``viewer.css``, ``viewer.js``) is package data beside them.
"""
