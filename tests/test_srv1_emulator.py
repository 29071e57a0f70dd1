"""The srv1 emulator's end-to-end tests, run in a pytest process of their own.

They pass alone (18 tests, about 20 s), but run late in the whole suite, in
the one long-lived test process, the interpreter aborted inside a small numpy
matrix product while an emulator was being built (twice in a row in a
clean-clone CI run; the cause, suspected to be native thread state that the
earlier tests leave behind, is not found yet).  A fresh process keeps such a
crash from taking the rest of the suite down, and it is still a failure here.
The cases themselves are in ``tests/srv1_emulator_cases.py``.
"""

import subprocess
import sys

from conftest import REPO


def test_the_srv1_emulator_cases_pass_in_a_process_of_their_own():
    cases = REPO / "tests" / "srv1_emulator_cases.py"
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(cases)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert " passed" in run.stdout.splitlines()[-1]
