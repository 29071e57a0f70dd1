"""The camera sensor model in trials: ``camera.sensor`` and ``camera.sensor_spread``.

``sensor: none`` (the default) leaves a rendered trial as it was, byte for
byte; a sensor model's images depend only on the seed; the config's errors
name the file and the YAML path; ``synth-grid --sensor`` writes the modelled
grid image; a CACHECONS trial through the SRV-1 model with the SRV-1 palette
sees pucks.
"""

from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest

from platforms.pybullet_sim.sensor import load_sensor
from platforms.pybullet_sim.sim import SENSOR_STREAM, PyBulletSim, sensor_path
from tools import cli
from tools.config import ConfigError, config_from_dict, load_config
from tools.trial import run_trial

RESULTS = ("metrics.csv", "robots.csv", "pucks.csv")


def _config(camera: dict, *, palette: str | None = None, steps: int = 12, seed: int = 0):
    data = {
        "robots": {"count": 2},
        "pucks": {"count": 12, "colours": 2},
        "arena": {"scale": 0.6},
        "camera": {"type": "rendered", **camera},
        "steps": steps,
        "seed": seed,
        "outputs": {"every": 2, "snapshots": [], "progress": False, "trace_every": 0},
    }
    if palette is not None:
        data["platform"] = {"params": {"palette": palette}}
    return config_from_dict(data)


def _results(tmp_path, name: str, cfg) -> dict[str, bytes]:
    out = tmp_path / name
    assert run_trial(cfg, out).summary["status"] == "complete"
    return {f: (out / f).read_bytes() for f in RESULTS}


def test_sensor_none_leaves_a_rendered_trial_byte_identical(tmp_path):
    default = _results(tmp_path, "default", _config({}))
    assert _results(tmp_path, "none", _config({"sensor": "none", "sensor_spread": 0})) == default


def test_a_sensor_model_is_deterministic_for_a_seed_and_differs_from_none(tmp_path):
    cfg = _config({"sensor": "srv1"}, palette="srv1")
    first = _results(tmp_path, "a", cfg)
    assert _results(tmp_path, "b", cfg) == first
    assert first != _results(tmp_path, "none", _config({}, palette="srv1"))


def test_the_images_go_through_the_model_with_each_robots_own_noise():
    model = load_sensor(sensor_path("srv1"))
    with PyBulletSim(n_robots=2, n_pucks=6, camera="rendered", seed=1) as clean:
        images = [o.image for o in clean.observe_all()]
    with PyBulletSim(n_robots=2, n_pucks=6, camera="rendered", seed=1, sensor=model) as sim:
        seen = [o.image for o in sim.observe_all()]
        sim.reset(1)  # re-seeds the noise: the same images again
        again = [o.image for o in sim.observe_all()]
    streams = np.random.SeedSequence([1, SENSOR_STREAM]).spawn(2)
    for r in range(2):
        want = model.apply(images[r], np.random.default_rng(streams[r]))
        assert np.array_equal(seen[r], want)
        assert np.array_equal(again[r], want)


def test_a_spread_draws_the_trials_sensor_once_from_its_seed():
    kw = dict(n_robots=1, n_pucks=4, camera="rendered", sensor="srv1", sensor_spread=1.0)
    with PyBulletSim(seed=2, **kw) as a, PyBulletSim(seed=2, **kw) as b:
        assert a.sensor == b.sensor
        fitted = load_sensor(sensor_path("srv1"))
        assert a.sensor != fitted
        a.reset(3)
        assert a.sensor != b.sensor
        a.reset(2)
        assert a.sensor == b.sensor
    with PyBulletSim(seed=2, **{**kw, "sensor_spread": 0.0}) as c:
        assert c.sensor == fitted


@pytest.mark.parametrize(
    ("camera", "message"),
    [
        (
            "{type: rendered, sensor: srv2}",
            "my.yaml: camera.sensor: unknown sensor model 'srv2'; did you mean 'srv1'? "
            "(allowed: none, srv1, or a sensor YAML file's path)",
        ),
        (
            "{type: projected, sensor: srv1}",
            "my.yaml: camera.sensor: srv1: a sensor model acts on the rendered camera's images, "
            "and camera.type is projected; set camera.type: rendered, or camera.sensor: none",
        ),
        (
            "{sensor: srv1}",
            "my.yaml: camera.sensor: srv1: a sensor model acts on the rendered camera's images",
        ),
        (
            "{type: rendered, sensor: srv1, sensor_spread: -0.5}",
            "my.yaml: camera.sensor_spread: must be >= 0 (0: as fitted), got -0.5",
        ),
        (
            "{type: rendered, sensor_spread: 0.5}",
            "my.yaml: camera.sensor_spread: 0.5 draws a sensor model's parameters, but "
            "camera.sensor is none",
        ),
        ("{type: rendered, sensor: ''}", "my.yaml: camera.sensor: must be none, a built-in"),
        ("{type: rendered, sensor: missing.yaml}", "my.yaml: camera.sensor: missing.yaml: no such"),
        (
            "{type: rendered, sensor: bad.yaml}",
            "my.yaml: camera.sensor: bad.yaml: lens.radius_px: must be in (0, 16384], got -3.0",
        ),
    ],
)
def test_config_errors_name_the_file_and_the_yaml_path(tmp_path, monkeypatch, camera, message):
    monkeypatch.chdir(tmp_path)  # a sensor file's path is relative to the working directory
    (tmp_path / "bad.yaml").write_text(
        "format: cachecons-sensor/1\nlens: {centre_px: [1, 2], radius_px: -3}\n"
        "light: {matrix: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}\n"
    )
    (tmp_path / "my.yaml").write_text(f"camera: {camera}\n")
    with pytest.raises(ConfigError) as e:
        load_config("my.yaml")
    assert str(e.value).startswith(message)


def test_a_sensor_file_by_path_and_the_srv1_palette_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.yaml").write_bytes(sensor_path("srv1").read_bytes())
    (tmp_path / "my.yaml").write_text(
        "camera: {type: rendered, sensor: mine.yaml}\nplatform: {params: {palette: srv1}}\n"
    )
    cfg = load_config("my.yaml")
    assert cfg.camera.sensor == "mine.yaml"
    assert cfg.platform.params == {"palette": "srv1"}


def test_the_sim_palette_with_a_sensor_warns_once(caplog):
    spec = _config({"sensor": "srv1"}).world_spec()
    with caplog.at_level(logging.WARNING, logger="platforms.pybullet_sim.sim"):
        PyBulletSim.from_spec(spec).close()
        PyBulletSim.from_spec(spec, palette="sim").close()
        warned = len(caplog.records)
        PyBulletSim.from_spec(spec, palette="srv1").close()
        PyBulletSim.from_spec(_config({}).world_spec()).close()
    assert warned == 2 and len(caplog.records) == 2
    assert "the sim palette, which is fitted to clean renders" in caplog.records[0].getMessage()


@pytest.mark.parametrize("size", [(160, 120), (320, 240)])
def test_synth_grid_writes_the_modelled_grid_beside_its_files(tmp_path, capsys, size):
    w, h = size
    args = ["synth-grid", "--sensor", "srv1", "--image-size", f"{w}x{h}", "-o", str(tmp_path)]
    assert cli.main(args) == 0
    image = cv2.imread(str(tmp_path / f"grid_srv1_{w}x{h}.png"))
    assert image.shape == (h, w, 3)
    assert (tmp_path / f"grid_{w}x{h}.png").is_file()  # what it writes without --sensor
    assert f"sensor_image: {tmp_path / f'grid_srv1_{w}x{h}.png'}" in capsys.readouterr().out
    # The fisheye's black border: the corners are dark, the middle is not.
    assert image[:3, :3].max() < 40 and image[h // 2, w // 2].mean() > 80
    assert cli.main([*args, "-o", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / f"grid_srv1_{w}x{h}.png").read_bytes() == (
        tmp_path / f"grid_srv1_{w}x{h}.png"
    ).read_bytes()


def test_synth_grid_refuses_an_unknown_sensor(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["synth-grid", "--sensor", "srv2", "-o", str(tmp_path)])
    assert e.value.code == 2
    assert "argument --sensor: unknown sensor model 'srv2'; did you mean 'srv1'?" in (
        capsys.readouterr().err
    )


def test_fit_sensor_runs_the_fit_with_the_options_given(monkeypatch, capsys):
    from pathlib import Path

    from tools.calibration import sensor_fit

    calls = []
    monkeypatch.setattr(sensor_fit, "run", lambda args, p: calls.append(vars(args)) or 0)
    assert cli.main(["fit-sensor"]) == 0
    assert cli.main(["fit-sensor", "--data", "d", "--robots", "7", "8", "--name", "cam"]) == 0
    assert calls[0]["data"] == Path("../shared/srv1_data") and calls[0]["robots"] == [113, 114, 115]
    assert (calls[1]["data"], calls[1]["robots"], calls[1]["name"]) == (Path("d"), [7, 8], "cam")
    with pytest.raises(SystemExit):
        cli.main(["fit-sensor", "--help"])
    ours = capsys.readouterr().out
    assert "usage: cachecons fit-sensor" in ours
    with pytest.raises(SystemExit):
        sensor_fit.main(["--help"])
    theirs = capsys.readouterr().out
    ours_options = ours.split("options:")[1].replace("  -v, --verbose       more log output\n", "")
    assert ours_options == theirs.split("options:")[1]  # one set of options, the fit's


def test_a_cachecons_trial_through_the_srv1_model_sees_pucks(tmp_path, monkeypatch):
    seen = []
    sense = PyBulletSim._sense

    def recording(self):
        obs = sense(self)
        seen.append(max(len(o.local_map.pucks) for o in obs))
        return obs

    monkeypatch.setattr(PyBulletSim, "_sense", recording)
    cfg = _config({"sensor": "srv1"}, palette="srv1", steps=20)
    assert cfg.behaviour.name == "cachecons"
    assert run_trial(cfg, tmp_path / "t").summary["status"] == "complete"
    assert len(seen) == 20 and max(seen) > 0  # sensed once per step


def test_a_learning_environment_draws_its_sensor_per_episode_from_the_episode_seed():
    gymnasium = pytest.importorskip("gymnasium")
    import tools.rl  # noqa: F401  (registers the environment)

    env = gymnasium.make(
        "cachecons/Sorting-v0",
        pucks={"count": 4, "colours": 2},
        robots={"count": 1},
        max_steps=3,
        camera={"type": "rendered", "sensor": "srv1", "sensor_spread": 1.0},
        platform={"params": {"palette": "srv1"}},
    )
    try:
        sim = env.unwrapped.world.platform
        drawn = {}
        for seed in (1, 2, 1):
            env.reset(seed=seed)
            drawn.setdefault(seed, []).append(sim.sensor)
        assert drawn[1][0] == drawn[1][1]  # the same episode seed, the same camera
        assert drawn[1][0] != drawn[2][0]  # another episode, another camera
    finally:
        env.close()
