"""Rescoring a trial from its recorded puck positions: the online metrics exactly, and "what if"."""

import csv
import json
import logging

import numpy as np
import pytest

from tools.cli import main
from tools.config import ConfigError, config_from_dict
from tools.experiments.rescore import rescore
from tools.trial import run_trial
from visionmap.clusters import LINK_DISTANCE_M

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)


def _trial(path, colours, behaviour="cachecons", seed=0):
    cfg = config_from_dict(
        {
            "steps": 600,
            "seed": seed,
            "behaviour": {"name": behaviour},
            "pucks": {"count": 24, "colours": colours},
            "robots": {"count": 3},
            "outputs": {"every": 50, "snapshots": [], "progress": False},
        }
    )
    run_trial(cfg, path, progress=False)
    return path


@pytest.fixture(scope="module")
def two_colours(tmp_path_factory):
    return _trial(tmp_path_factory.mktemp("r") / "t", 2)


@pytest.fixture(scope="module")
def one_colour(tmp_path_factory):
    return _trial(tmp_path_factory.mktemp("r") / "t", 1, behaviour="probseek", seed=3)


def _metrics(d):
    with open(d / "metrics.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("which", ["two_colours", "one_colour"])
def test_rescore_with_the_trials_settings_is_the_online_metrics_exactly(which, request):
    d = request.getfixturevalue(which)
    r = rescore(d)
    s = json.loads((d / "summary.json").read_text())
    assert (r.stc, r.twc, float(r.pc[-1])) == (s["stc"], s["twc"], s["final_pc"])
    m = _metrics(d)
    assert [int(x["step"]) for x in m] == r.steps.tolist()
    assert [x["pc"] for x in m] == [f"{v:.4f}" for v in r.pc]
    for k, c in enumerate(r.colours):
        assert [int(x[f"largest_{c}"]) for x in m] == r.largest[:, k].tolist()
    assert r.position_decimals == 5
    assert r.pc.min() < r.pc.max()  # the trial did sort something: the check is not vacuous


def test_rescore_answers_what_if(one_colour, two_colours):
    default = rescore(one_colour)
    huge = rescore(one_colour, link_distance_m=10.0)
    assert huge.pc.tolist() == [100.0] * len(huge.steps)
    assert huge.clusters[:, 0].tolist() == [1] * len(huge.steps)
    assert huge.stc == 0 and huge.twc == 1.0
    # pucks are 6.3 cm wide: with a 5 cm link no two touch, every puck is its own cluster
    tiny = rescore(one_colour, link_distance_m=0.05)
    assert tiny.largest.max() == 1 and tiny.clusters[:, 0].tolist() == [24] * len(tiny.steps)
    assert tiny.stc == -1
    wider = rescore(one_colour, link_distance_m=0.2)
    # a longer link only merges clusters
    assert np.all(tiny.pc <= default.pc) and np.all(default.pc <= wider.pc)
    assert np.all(wider.pc <= huge.pc) and wider.pc.sum() > default.pc.sum()
    two = rescore(two_colours, link_distance_m=10.0)
    assert two.pc.tolist() == [100.0] * len(two.steps)  # one cluster per colour
    assert two.clusters.tolist() == [[1, 1]] * len(two.steps)


def test_uncertain_records_are_counted(two_colours, tmp_path):
    """A same-coloured pair 3 um beyond the link distance: 5 decimals cannot tell the side."""
    d = tmp_path / "t"
    d.mkdir()
    for f in ("config.yaml", "summary.json", "metrics.csv"):
        (d / f).write_bytes((two_colours / f).read_bytes())
    with open(two_colours / "pucks.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    last = rows[-1][0]
    block = [r for r in rows[1:] if r[0] == last]
    a = block[0]
    b = next(r for r in block[1:] if r[4] == a[4])
    b[2], b[3] = f"{float(a[2]) + LINK_DISTANCE_M + 3e-6:.5f}", a[3]
    with open(d / "pucks.csv", "w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)
    assert rescore(d).uncertain_records == 1
    assert rescore(two_colours).uncertain_records == 0


def test_command_prints_one_json_object(two_colours, capsys):
    assert main(["rescore", str(two_colours)]) == 0
    out = json.loads(capsys.readouterr().out)
    s = json.loads((two_colours / "summary.json").read_text())
    assert (out["stc"], out["twc"], out["final_pc"]) == (s["stc"], s["twc"], s["final_pc"])
    assert set(out["final_clusters"]) == {"red", "green"}
    assert out["link_distance_m"] == LINK_DISTANCE_M
    assert main(["rescore", str(two_colours), "--link-distance-m", "10"]) == 0
    assert json.loads(capsys.readouterr().out)["final_pc"] == 100.0


def test_bad_input(tmp_path, two_colours):
    with pytest.raises(ConfigError, match="not a trial directory"):
        rescore(tmp_path)
    with pytest.raises(ValueError, match="link_distance_m must be > 0, got -1"):
        rescore(two_colours, link_distance_m=-1)
    assert main(["rescore", str(tmp_path)]) == 2
