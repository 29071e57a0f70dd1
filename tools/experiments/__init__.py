"""The experiment tools: ``cachecons sweep``, ``cachecons rescore`` and ``cachecons report``.

:mod:`.sweep` runs blocks of paired trials (locally, each in a :mod:`.worker`
process, or on a Dask cluster), :mod:`.rescore` scores a trial again from its
recorded puck positions, and :mod:`.report` makes the paper's figures and
statistics from sweep directories.

Importing this package imports nothing else: a sweep's worker processes import
:mod:`.worker` before numpy loads (its thread limits must come first).
"""
