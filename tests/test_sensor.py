"""The sensor model's stages on synthetic inputs with known answers, its file, and its fit."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest
import yaml

from platforms.pybullet_sim import sensor as S
from tools.calibration import sensor_fit as F

SIZE = (320, 240)


def _flat(level: float, size: tuple[int, int] = SIZE) -> np.ndarray:
    return np.full((size[1], size[0], 3), level, np.uint8)


def test_lens_gain_circle_and_vignette():
    g = S.lens_gain(
        SIZE, centre_px=(150.0, 110.0), radius_px=100.0, edge_px=0.0, vignette=(-0.4, 0.1)
    )
    assert g[110, 150] == pytest.approx(1.0)
    assert g[110, 250] == pytest.approx(1 - 0.4 + 0.1, abs=1e-6)  # on the circle: rho = 1
    assert g[110, 251] == 0.0 and g[0, 0] == 0.0
    assert g[110, 200] == pytest.approx(1 - 0.4 * 0.25 + 0.1 * 0.0625, abs=1e-6)


def test_image_circle_measured_back():
    model = S.SensorModel("t", centre_px=(76.0, 58.5), radius_px=70.0, edge_px=1.5, jpeg_quality=90)
    out = model.apply(_flat(200), np.random.default_rng(1))
    cx, cy, r, edge, rms = F.image_circle(out)
    assert (cx, cy) == pytest.approx((76.5 * 2 - 0.5, 58.5 * 2 + 0.5), abs=0.6)
    assert r == pytest.approx(140.0, abs=0.8)
    assert 1.0 <= edge <= 5.0 and rms < 1.0


@pytest.mark.parametrize(
    ("read", "shot", "level"), [(2.0, 0.0, 10), (1.0, 0.05, 180), (0.5, 0.2, 100)]
)
def test_noise_level_measured_back(read, shot, level):
    x = np.full((400, 400, 3), float(level), np.float32)
    y = S.noise(x, np.random.default_rng(3), read_dn=read, shot_dn=shot)
    assert y.std() == pytest.approx(np.sqrt(read**2 + shot * level), rel=0.02)
    assert y.mean() == pytest.approx(level, abs=0.05)


@pytest.mark.parametrize("quality", [20, 50, 75, 94, 100])
def test_jpeg_quality_round_trip(quality):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (64, 64, 3), dtype=np.uint8)
    ok, data = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok and F.jpeg_quality_of(data.tobytes()) == quality
    out = S.jpeg(img, quality=quality)
    assert out.shape == img.shape and out.dtype == np.uint8


@pytest.mark.parametrize("sampling", ["4:4:4", "4:2:2", "4:2:0"])
def test_jpeg_sampling_round_trip(sampling):
    img = np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    options = [cv2.IMWRITE_JPEG_QUALITY, 90, cv2.IMWRITE_JPEG_SAMPLING_FACTOR]
    ok, data = cv2.imencode(".jpg", img, [*options, S.JPEG_SAMPLINGS[sampling]])
    assert ok and F.jpeg_sampling_of(data.tobytes()) == sampling
    # Halving the chroma loses colour detail that keeping it does not.
    err = np.abs(S.jpeg(img, quality=100, sampling=sampling).astype(int) - img).mean()
    assert (err < 2.0) == (sampling == "4:4:4")
    with pytest.raises(ValueError, match="sampling must be one of"):
        S.jpeg(img, quality=90, sampling="4:1:1")


def test_light_known_answers():
    img = np.array([[[10, 100, 250], [0, 0, 0]]], np.uint8)
    same = S.light(img, matrix=np.eye(3), white_balance=(1, 1, 1), black=(0, 0, 0), gamma=2.2)
    assert same == pytest.approx(img.astype(np.float32), abs=1e-3)
    m = np.array([[0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    out = S.light(img, matrix=m, white_balance=(1.0, 0.5, 1.0), black=(0.1, 0, 0), gamma=1.0)
    assert out[0, 0] == pytest.approx([55 + 25.5, 50, 250], abs=1e-3)
    assert out[0, 1] == pytest.approx([25.5, 0, 0], abs=1e-3)


def test_blur_keeps_the_mean_and_smooths():
    x = np.zeros((41, 41, 3), np.float32)
    x[20, 20] = 100.0
    y = S.blur(x, sigma_px=1.5)
    assert y.sum() == pytest.approx(x.sum(), rel=1e-4)
    assert y.max() < 10 and S.blur(x, sigma_px=0) is not None


def test_blur_across_and_down_apart():
    x = np.zeros((41, 41, 3), np.float32)
    x[20, 20] = 100.0
    y = S.blur(x, sigma_px=1.5, sigma_y_px=0.0)  # across only: the row spreads, the column not
    assert y.sum() == pytest.approx(x.sum(), rel=1e-4)
    assert y[19].max() == 0.0 and y[20, 18, 0] > 5.0
    z = S.blur(x, sigma_px=1.5, sigma_y_px=0.8)
    # Each axis's spread measured back: the variance of the spread along it.
    w = z[:, :, 0] / z[:, :, 0].sum()
    k = np.arange(41) - 20
    assert float((w.sum(axis=0) * k**2).sum()) == pytest.approx(2.25, rel=0.05)
    assert float((w.sum(axis=1) * k**2).sum()) == pytest.approx(0.64, rel=0.05)
    with pytest.raises(ValueError, match="sigma_px and sigma_y_px must be >= 0"):
        S.blur(x, sigma_px=1.0, sigma_y_px=-1.0)


def test_same_seed_same_image_bit_for_bit():
    model = S.load_sensor(S.builtin_sensor_path("srv1"))
    img = np.random.default_rng(5).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    a = model.apply(img, np.random.default_rng(7))
    b = model.apply(img, np.random.default_rng(7))
    c = model.apply(img, np.random.default_rng(8))
    assert a.dtype == np.uint8 and a.shape == img.shape
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_lengths_scale_with_the_image():
    model = S.SensorModel("t", centre_px=(80.0, 60.0), radius_px=50.0, edge_px=0.0)
    small, big = model.gain((160, 120)), model.gain((640, 480))
    assert (small > 0).sum() * 16 == pytest.approx((big > 0).sum(), rel=0.02)


def test_file_round_trip_and_errors(tmp_path):
    model = S.load_sensor(S.builtin_sensor_path("srv1"))
    p = tmp_path / "cam.yaml"
    p.write_text(model.to_yaml())
    again = S.load_sensor(p)
    assert again == replace(model, name="srv1")
    bad = p.read_text().replace("quality: ", "qualty: ")
    p.write_text(bad)
    with pytest.raises(
        S.SensorError, match=r"cam.yaml: jpeg.qualty: unknown key; did you mean 'quality'"
    ):
        S.load_sensor(p)
    p.write_text(model.to_yaml().replace("gamma: ", "gamma: -"))
    with pytest.raises(S.SensorError, match=r"light.gamma: must be in \(0, 10\], got -"):
        S.load_sensor(p)
    with pytest.raises(S.SensorError, match="no such file"):
        S.load_sensor(tmp_path / "none.yaml")


def _synthetic_scene() -> F.GridView:
    """A clean scene with the grid's classes: floor, 28 puck tops, a wall band, a blue robot."""
    w, h = SIZE
    img = np.full((h, w, 3), 210, np.uint8)
    img[: h // 5] = 20  # the wall
    img[int(0.85 * h) :, w // 3 : 2 * w // 3] = (200, 30, 20)  # the robot's blue
    u = np.linspace(60, 260, 7)
    v = np.linspace(70, 170, 4)
    puck_uv = np.array([(a, b) for b in v for a in u])
    colour = np.array([(i // 7 + i % 7 + 1) % 2 for i in range(28)])
    for (a, b), k in zip(puck_uv, colour, strict=True):
        cv2.circle(img, (int(a), int(b)), 7, (30, 200, 40) if k else (40, 30, 220), -1)
    wall = np.zeros((h, w), bool)
    wall[: h // 5] = True
    return F.GridView(
        image=img,
        puck_uv=puck_uv,
        puck_colour=colour,
        puck_bgr=F.sample_colours(img, puck_uv, 2.0),
        floor_uv=F.floor_points(puck_uv),
        wall=wall,
        robot=F._blue(img),
        grid=F._hull_mask(SIZE, puck_uv),
    )


def _as_real(model: S.SensorModel, clean: F.GridView, seed: int) -> tuple[F.GridView, bytes]:
    """The clean scene seen through ``model``: a view of it, and its JPEG file's bytes."""
    img = model.apply(clean.image, np.random.default_rng(seed))
    options = [cv2.IMWRITE_JPEG_QUALITY, model.jpeg_quality, cv2.IMWRITE_JPEG_SAMPLING_FACTOR]
    ok, data = cv2.imencode(".jpg", img, [*options, S.JPEG_SAMPLINGS[model.jpeg_sampling]])
    assert ok
    return (
        replace(
            clean,
            image=img,
            puck_bgr=F.sample_colours(img, clean.puck_uv, 2.0),
            wall=clean.wall
            & (
                S.lens_gain(
                    SIZE, centre_px=(159.5, 119.5), radius_px=150, edge_px=0, vignette=(0, 0)
                )
                > 0
            ),
            robot=F._blue(img) & clean.robot,
        ),
        data.tobytes(),
    )


@pytest.mark.slow
def test_fit_recovers_known_parameters():
    truth = S.SensorModel(
        "truth",
        centre_px=(79.0, 60.5),
        radius_px=76.0,
        edge_px=2.0,
        vignette=(-0.25, 0.0),
        matrix=((0.9, 0.1, 0.0), (0.05, 0.9, 0.05), (0.0, 0.1, 0.9)),
        white_balance=(0.85, 0.8, 0.9),
        black=(0.02, 0.03, 0.04),
        gamma=1.0,
        read_dn=1.5,
        shot_dn=0.02,
        blur_px=0.6,
        blur_y_px=0.3,
        jpeg_quality=88,
        jpeg_sampling="4:2:2",
    )
    clean = _synthetic_scene()
    pairs = [_as_real(truth, clean, seed) for seed in (1, 2)]
    fit = F.fit_sensor([v for v, _ in pairs], [clean, clean], [d for _, d in pairs], name="t")
    m = fit.model
    assert (m.jpeg_quality, m.jpeg_sampling) == (88, "4:2:2")
    assert m.centre_px == pytest.approx(truth.centre_px, abs=0.5)
    assert m.radius_px == pytest.approx(truth.radius_px, abs=0.5)
    assert m.gamma == pytest.approx(truth.gamma, abs=0.1)
    assert m.white_balance == pytest.approx(truth.white_balance, abs=0.08)
    assert m.blur_px == pytest.approx(truth.blur_px, abs=0.2)
    assert m.blur_y_px == pytest.approx(truth.blur_y_px, abs=0.2)
    assert m.read_dn == pytest.approx(truth.read_dn, rel=0.35)
    for k in ("red", "green", "floor", "wall", "robot", "border"):
        assert fit.residuals[f"colour_{k}_dn"] < 4.0, k


@pytest.mark.srv1_data
@pytest.mark.slow
def test_fit_on_the_real_grid_images(srv1_data):
    fit, real, _ = F.fit_srv1(srv1_data)
    assert len(real) == 3
    assert (fit.model.jpeg_quality, fit.model.jpeg_sampling) == (94, "4:2:2")
    assert 90 < fit.residuals["circle_edge_angle_deg"] < 95
    assert 70 < fit.model.radius_px < 82
    assert fit.residuals["circle_rms_px"] < 1.0
    shipped = S.load_sensor(S.builtin_sensor_path("srv1"))
    assert shipped.radius_px == pytest.approx(fit.model.radius_px, abs=0.01)


def test_noise_and_blur_by_size():
    model = S.SensorModel(
        "t",
        read_dn=2.0,
        shot_dn=0.1,
        blur_px=0.5,
        blur_y_px=0.25,
        sizes=(S.SizeNoise((160, 120), 1.0, 0.2, 0.4), S.SizeNoise((320, 240), 1.0, 0.2, 0.6, 0.3)),
    )
    assert model.noise_at((160, 120)) == S.SizeNoise((160, 120), 1.0, 0.2, 0.4)
    assert model.noise_at((320, 240)).blur_y_px == 0.3
    assert model.noise_at((640, 480)) == S.SizeNoise((640, 480), 2.0, 0.1, 2.0, 1.0)
    text = model.to_yaml()
    assert "sizes:" in text
    assert S.sensor_from_dict(yaml.safe_load(text)) == model
    twice = text.replace(
        "sizes:\n", "sizes:\n- {size: [160, 120], read_dn: 1, shot_dn: 0, blur_px: 0}\n"
    )
    with pytest.raises(S.SensorError, match=r"sizes: each size at most once"):
        S.sensor_from_dict(yaml.safe_load(twice))


# --- domain randomisation ----------------------------------------------------------------


def _srv1() -> S.SensorModel:
    return S.load_sensor(S.builtin_sensor_path("srv1"))


def test_randomised_spread_zero_is_identity():
    model, rng = _srv1(), np.random.default_rng(5)
    state = rng.bit_generator.state
    assert model.randomised(rng, 0.0) is model
    assert rng.bit_generator.state == state  # nothing drawn
    with pytest.raises(ValueError, match="spread must be"):
        model.randomised(rng, -0.5)
    with pytest.raises(ValueError, match="spread must be"):
        model.randomised(rng, float("nan"))


def test_randomised_same_generator_state_same_model():
    model = _srv1()
    a = model.randomised(np.random.default_rng(11), 1.0)
    b = model.randomised(np.random.default_rng(11), 1.0)
    c = model.randomised(np.random.default_rng(12), 1.0)
    assert a == b and a != c and a != model
    img = np.full((120, 160, 3), 120, np.uint8)
    out_a = a.apply(img, np.random.default_rng(0))
    assert np.array_equal(out_a, b.apply(img, np.random.default_rng(0)))


@pytest.mark.parametrize("spread", [0.5, 1.0, 2.0, 50.0])
def test_randomised_draws_in_range_and_valid(spread):
    model, rng = _srv1(), np.random.default_rng(7)
    h = lambda key, k=0: np.sqrt(3) * spread * S.RANDOMISATION_SD[key][k] + 1e-9  # noqa: E731
    for _ in range(40):
        m = model.randomised(rng, spread)
        assert abs(m.centre_px[0] - model.centre_px[0]) <= h("centre_px", 0)
        assert abs(m.centre_px[1] - model.centre_px[1]) <= h("centre_px", 1)
        assert m.radius_px > 0 and abs(m.radius_px - model.radius_px) <= h("radius_px")
        assert 0 <= m.edge_px <= model.edge_px + h("edge_px")
        assert abs(m.vignette[0] - model.vignette[0]) <= h("vignette_edge")
        assert m.vignette[1] == model.vignette[1] and m.matrix == model.matrix
        assert 0 < m.gamma <= 10 and abs(m.gamma - model.gamma) <= h("gamma")
        for k in range(3):
            ratio = m.white_balance[k] / model.white_balance[k]
            assert abs(np.log(ratio)) <= h("log_white_balance", k)
            assert 0 <= m.black[k] < 1 and abs(m.black[k] - model.black[k]) <= h("black", k)
        assert 0 <= m.read_dn <= model.read_dn * (1 + h("read_rel"))
        assert 0 <= m.shot_dn <= model.shot_dn * (1 + h("shot_rel"))
        assert 1 <= m.jpeg_quality <= 100
        assert abs(m.jpeg_quality - model.jpeg_quality) <= h("jpeg_quality") + 0.5
        assert m.jpeg_sampling == model.jpeg_sampling
        assert [n.image_size for n in m.sizes] == [n.image_size for n in model.sizes]
        # Valid by the file's schema: it reads back as the same model.
        again = S.sensor_from_dict(yaml.safe_load(m.to_yaml()), source="drawn.yaml")
        assert again.jpeg_quality == m.jpeg_quality and again.sizes[0].image_size == (160, 120)


# --- the real palette on the modelled grid image -----------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(("size", "seeds"), [((320, 240), (0, 1, 2)), ((160, 120), (0, 1, 2, 3))])
def test_find_grid_with_the_srv1_palette_on_the_modelled_grid(size, seeds):
    """The real robots' palette finds all 28 of the grid's pucks on the modelled render
    of the grid, whatever the noise's seed."""
    least = 28
    from visionmap.gridfind import find_grid
    from visionmap.palette import builtin_palette_path, load_palette

    palette = load_palette(builtin_palette_path("srv1"))
    clean = F.sim_view(size)
    model = _srv1()
    for seed in seeds:
        found = find_grid(model.apply(clean.image, np.random.default_rng(seed)), palette=palette)
        assert len(found.used()) >= least, (seed, found.report_lines())


def test_the_byte_normals_are_the_normals_quantiles_at_their_bytes():
    """standard_normal_bytes against the slow, obvious draw: the same bytes through the
    inverse normal CDF at each byte's level, scaled to unit variance."""
    from statistics import NormalDist

    shape = (7, 11, 3)
    got = S.standard_normal_bytes(np.random.default_rng(5), shape)
    raw = np.frombuffer(np.random.default_rng(5).bytes(7 * 11 * 3), dtype=np.uint8)
    levels = np.array([NormalDist().inv_cdf((k + 0.5) / 256) for k in range(256)])
    want = (levels / levels.std())[raw].reshape(shape)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    big = S.standard_normal_bytes(np.random.default_rng(6), (400_000,))
    assert abs(float(big.mean())) < 0.01 and abs(float(big.std()) - 1.0) < 0.01
    assert float(np.abs(big).max()) < 2.9  # the quantiles stop at the 1/512 tails


def _lens_then_light(model, img):
    """The oracle of the fused stages: the lens, then the light, each on its own."""
    h, w = img.shape[:2]
    return S.light(
        S.lens(img, gain=model.gain((w, h))),
        matrix=np.asarray(model.matrix),
        white_balance=model.white_balance,
        black=model.black,
        gamma=model.gamma,
    )


@pytest.mark.parametrize(
    ("vignette", "gamma"),
    [((-0.04, -0.06), 0.8), ((0.3, 0.2), 2.2), ((-0.5, 0.0), 1.0)],
    ids=["srv1-like", "gain-above-one", "linear"],
)
def test_fused_lens_and_light_match_the_stages(vignette, gamma):
    """lens_light_u8 against its oracle, the two stages one after the other."""
    model = replace(
        S.load_sensor(S.builtin_sensor_path("srv1")),
        vignette=vignette,
        gamma=gamma,
        white_balance=(1.3, 0.9, 1.1),
    )
    img = np.random.default_rng(3).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    slow = _lens_then_light(model, img)
    fast = S.lens_light_u8(img, model.plan((160, 120)))
    assert model.plan((160, 120)).gain_above_one == (vignette[0] > 0)
    assert fast.dtype == np.float32 and fast.shape == img.shape
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-2)  # DN; float32 order


def test_apply_is_the_stages_in_order():
    """apply against lens, light, noise, blur and JPEG called one by one, same draws."""
    model = S.load_sensor(S.builtin_sensor_path("srv1"))
    img = np.random.default_rng(4).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    x = _lens_then_light(model, img)
    n = model.noise_at((320, 240))
    x = S.noise(x, np.random.default_rng(9), read_dn=n.read_dn, shot_dn=n.shot_dn)
    x = S.blur(x, sigma_px=n.blur_px, sigma_y_px=n.blur_y_px)
    slow = S.jpeg(x, quality=model.jpeg_quality, sampling=model.jpeg_sampling)
    fast = model.apply(img, np.random.default_rng(9))
    diff = np.abs(fast.astype(int) - slow.astype(int))
    # The fused stages differ in float32's last bits, which can round a value to the
    # other side before the JPEG; the JPEG spreads such a flip over its block.
    assert diff.max() <= 8 and (diff > 0).mean() < 0.005
    with pytest.raises(ValueError, match="uint8"):
        model.apply(img.astype(np.float32), np.random.default_rng(9))
