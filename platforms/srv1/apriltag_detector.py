"""A pupil-apriltags detector that frees its C resources in a safe order.

pupil-apriltags 1.0.4's ``Detector.__del__`` destroys the tag families first
and the detector second.  ``apriltag_detector_destroy`` then walks the
detector's list of families, which still points at the freed ones, and
``quick_decode_uninit`` reads and frees through them: a use-after-free.  It
seldom fails at once.  It corrupts the C heap, and the process aborts later,
somewhere else, often in the next ``Detector`` constructor
(pupil-labs/apriltags#65 has the upstream fix, not released).  Detaching the
families from the detector first (``apriltag_detector_clear_families``, part
of the library's public API) makes the upstream order harmless: the decode
tables are freed while the families are alive, and the detector's list is
empty when it is destroyed.  ``tests/test_srv1_tracker.py`` checks the order
of the C calls, and runs valgrind's memcheck on this detector and on the
plain one.

This module imports pupil-apriltags; import it where a detector is built.
"""

from __future__ import annotations

from pupil_apriltags import Detector


class TagDetector(Detector):
    """``pupil_apriltags.Detector`` whose destruction does not corrupt the heap."""

    def __del__(self) -> None:
        ptr = getattr(self, "tag_detector_ptr", None)  # unset if __init__ failed early
        if ptr is not None:
            self.libc.apriltag_detector_clear_families.restype = None
            self.libc.apriltag_detector_clear_families(ptr)
        super().__del__()
