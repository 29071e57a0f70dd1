"""Which errors the command line shows as the user's, and which as its own bugs."""

from __future__ import annotations

import pytest

from tools.cli import main, user_error_message
from tools.config import ConfigError
from tools.experiments import report
from visionmap.calibration import CalibrationInputError
from visionmap.errors import InputError


def _raising(error: BaseException):
    def run(args):
        raise error

    return run


@pytest.mark.parametrize("verbose", [False, True])
def test_a_plain_value_error_is_an_internal_error(monkeypatch, capsys, tmp_path, verbose):
    monkeypatch.setattr(report, "_main", _raising(ValueError("shapes (3,) and (4,) differ")))
    code = main(["report", str(tmp_path), *(["-v"] if verbose else [])])
    err = capsys.readouterr().err
    assert code == 1
    last = err.strip().splitlines()[-1]
    assert last.startswith("cachecons report: internal error: ValueError: shapes (3,) and (4,)")
    if verbose:
        assert "Traceback (most recent call last)" in err and "in run" in err
    else:
        assert "Traceback" not in err and last.endswith("(run with -v for the traceback)")


def test_the_projects_own_errors_are_one_line_and_status_2(monkeypatch, capsys, tmp_path):
    bad = ConfigError("my.yaml: robots.count: must be in 1..256, got 0")
    monkeypatch.setattr(report, "_main", _raising(bad))
    assert main(["report", str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"cachecons report: error: {bad}\n"


def test_user_error_message_knows_the_projects_classes():
    assert user_error_message(CalibrationInputError("clicks.csv: line 3: 2 columns")) is not None
    assert user_error_message(InputError("x")) == "x"
    assert user_error_message(ValueError("x")) is None
    assert user_error_message(KeyError("x")) is None
    missing = FileNotFoundError(2, "No such file or directory", "cal.npz")
    assert user_error_message(missing) == "cal.npz: No such file or directory"
