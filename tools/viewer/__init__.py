"""The trial viewer: its trace, its server and exporter, and its page.

:mod:`tools.viewer.trace` records and reads back what the page replays;
:mod:`tools.viewer.source` reads a trial directory as the page sees it;
:mod:`tools.viewer.export` packs its frames and writes the page as one file;
:mod:`tools.viewer.server` is ``cachecons view``.  The page itself
(``index.html``, ``viewer.css``, ``viewer.js``) is package data beside them.
"""
