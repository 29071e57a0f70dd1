"""The fast perception against a slow, obvious reference, on many random scenes.

``reference_perceive`` is written from the paper's description (section 2.2)
and REFERENCE section 3, with this project's documented choices (the module
docstring of ``visionmap.perceive`` and ``PerceptionParams``), one image at a
time and one colour at a time, in plain numpy, OpenCV and Python loops.  It
shares no code with ``visionmap.perceive``.  The property tests draw random
label images (pucks of every colour, pucks that touch, fragments and specks,
clusters, other robots, robot pixels on the robot's own edge, the carried puck,
pucks cut by the edge of the view, junk where the floor is not seen) and check
that the single-image and the batch functions give exactly what it gives.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import visionmap
from visionmap import calibration as C
from visionmap import labels as L
from visionmap import synthetic as S
from visionmap.palette import load_palette
from visionmap.perceive import (
    DEFAULT_PARAMS,
    PerceptionParams,
    perceive,
    perceive_batch,
    perceive_labels,
    perceive_labels_batch,
    perceive_samples_batch,
    segment,
)
from visionmap.types import Cluster, LocalMap, OccupancyGrid, Puck

# --------------------------------------------------------------------------- the reference


def reference_ground(lut: np.ndarray, u: float, v: float) -> tuple[float, float]:
    """The ground point at sub-pixel ``(u, v)``: OpenCV's bilinear lookup in the
    calibration table, or the nearest pixel's entry where a neighbour does not see the
    floor (NaN when that one does not either)."""
    m = np.array([[[u, v]]], np.float32)
    x, y = cv2.remap(lut, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0, 0]
    if math.isnan(x):
        x, y = cv2.remap(lut, m, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)[0, 0]
    return float(x), float(y)


def reference_grid(seen: np.ndarray, cal: C.Calibration, cell_m: float) -> OccupancyGrid:
    """The occupancy grid: 1-cell squares in the robot frame spanning the ground points
    of every pixel that sees the floor; each pixel that sees the floor and is not in the
    gripper hole writes its label into its cell, in raster order (the last one wins);
    cells no pixel writes stay UNSEEN."""
    g = cal.lut.astype(float)
    valid = cal.valid
    xs, ys = g[..., 0][valid], g[..., 1][valid]
    x_min = math.floor(xs.min() / cell_m) * cell_m
    x_max = math.ceil(xs.max() / cell_m) * cell_m
    y_min = math.floor(ys.min() / cell_m) * cell_m
    y_max = math.ceil(ys.max() / cell_m) * cell_m
    cols = round((x_max - x_min) / cell_m) + 1
    rows = round((y_max - y_min) / cell_m) + 1
    grid = np.full((rows, cols), L.UNSEEN, np.uint8)
    vv, uu = np.nonzero(valid & ~cal.gripper_hole)  # raster order
    i = np.floor(0.5 + (y_max - g[vv, uu, 1]) / cell_m).astype(int)
    j = np.floor(0.5 + (g[vv, uu, 0] - x_min) / cell_m).astype(int)
    # The last pixel per cell is the first one in reverse raster order.
    cells, first = np.unique((i * cols + j)[::-1], return_index=True)
    grid.ravel()[cells] = seen[vv, uu][::-1][first]
    return OccupancyGrid(labels=grid, cell_m=cell_m, x_min_m=x_min, y_max_m=y_max)


def reference_clusters(pucks: list[Puck], names: tuple[str, ...], link_m: float) -> list[Cluster]:
    """Clusters: per colour, the connected components of the graph whose edges join
    pucks closer than the link distance; by colour, then by lowest member."""
    n = len(pucks)
    adj = [[False] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            if i != j and pucks[i].colour_index == pucks[j].colour_index:
                dx = pucks[i].xy_m[0] - pucks[j].xy_m[0]
                dy = pucks[i].xy_m[1] - pucks[j].xy_m[1]
                adj[i][j] = dx * dx + dy * dy < link_m**2
    seen_: set[int] = set()
    out = []
    for start in range(n):
        if start in seen_:
            continue
        comp, todo = {start}, [start]
        while todo:
            k = todo.pop()
            for j in range(n):
                if adj[k][j] and j not in comp:
                    comp.add(j)
                    todo.append(j)
        seen_ |= comp
        members = sorted(comp)
        c = pucks[start].colour_index
        out.append(
            Cluster(
                colour=names[c],
                colour_index=c,
                size=len(members),
                centroid_m=(
                    sum(pucks[k].xy_m[0] for k in members) / len(members),
                    sum(pucks[k].xy_m[1] for k in members) / len(members),
                ),
                members=tuple(members),
                degrees=tuple(sum(adj[k]) for k in members),
                contains_gripper=any(pucks[k].in_gripper for k in members),
            )
        )
    out.sort(key=lambda c: (c.colour_index, c.members[0]))
    return out


def reference_perceive(
    label_image: np.ndarray,
    cal: C.Calibration,
    palette=None,
    *,
    params: PerceptionParams = DEFAULT_PARAMS,
    previous_carried: str | None = None,
    colours: tuple[str, ...] | None = None,
) -> LocalMap:
    """One label image to its local map, the slow and obvious way."""
    h, w = label_image.shape
    if palette is not None:
        names = tuple(c.name for c in palette.pucks)
        lin = w / palette.reference_size[0]
        min_area = [c.min_area_px * lin**2 for c in palette.pucks]
    else:
        names = tuple(colours or L.DEFAULT_PUCK_COLOURS)
        lin = w / 160
        min_area = [0.0] * len(names)
    # 1. Pixels that do not see the floor are UNSEEN.
    seen = np.where(cal.valid, label_image, L.UNSEEN).astype(np.uint8)
    # 2. The occupancy grid.
    grid = reference_grid(seen, cal, params.cell_m)
    # 3. Blobs: per colour, 8-connected components; centroid = mean pixel; ground point.
    blobs = []
    for k in range(len(names)):
        n, comp = cv2.connectedComponents(
            (seen == L.PUCK_BASE + k).astype(np.uint8), connectivity=8
        )
        for b in range(1, n):
            vv, uu = np.nonzero(comp == b)  # raster order
            area = len(uu)
            u, v = int(uu.sum()) / area, int(vv.sum()) / area
            x, y = reference_ground(cal.lut, u, v)
            iu, iv = min(math.floor(u + 0.5), w - 1), min(math.floor(v + 0.5), h - 1)
            blobs.append(
                {
                    "first": (int(vv[0]), int(uu[0])),
                    "colour": k,
                    "area": area,
                    "uv": (u, v),
                    "xy": (x, y),
                    "pixels": (vv, uu),
                    "in_hole": bool(cal.gripper_hole[iv, iu] and cal.valid[iv, iu]),
                }
            )
    blobs.sort(key=lambda b: b["first"])  # all colours, in raster order of first pixel

    def d2(a, b):
        dx, dy = a["xy"][0] - b["xy"][0], a["xy"][1] - b["xy"][1]
        return dx * dx + dy * dy

    # Blobs below their colour's minimum area, or centred where the floor is not seen, go.
    ok = [b["area"] >= min_area[b["colour"]] and not math.isnan(b["xy"][0]) for b in blobs]
    # A blob near a much larger blob of its colour is a fragment of that puck.
    frag = [
        params.fragment_m > 0
        and any(
            ok[j]
            and blobs[j]["colour"] == b["colour"]
            and blobs[j]["area"] >= params.fragment_area_ratio * b["area"]
            and d2(b, blobs[j]) < params.fragment_m**2
            for j in range(len(blobs))
            if j != i
        )
        for i, b in enumerate(blobs)
    ]
    keep = [o and not f for o, f in zip(ok, frag, strict=True)]
    # 4. The gripper puck: the largest kept blob centred in the hole (first of equals).
    gripper = None
    for i, b in enumerate(blobs):
        if keep[i] and b["in_hole"] and (gripper is None or b["area"] > blobs[gripper]["area"]):
            gripper = i
    if gripper is not None:
        for i, b in enumerate(blobs):
            if i != gripper and (
                b["in_hole"] or d2(b, blobs[gripper]) < params.gripper_fragment_m**2
            ):
                keep[i] = False
    # 5. Pucks near another robot's pixels (not the robot's own edge) go.
    body = cal.gripper_body
    own_edge = np.zeros_like(body)
    for v, u in zip(*np.nonzero(body), strict=True):
        own_edge[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2] = True
    own_edge &= ~body
    rv, ru = np.nonzero((seen == L.ROBOT) & ~own_edge)
    r_px = max(1, round(params.robot_clearance_px * lin))
    removed = 0
    for i, b in enumerate(blobs):
        if keep[i] and i != gripper and params.robot_clearance_px > 0 and len(rv):
            vv, uu = b["pixels"]
            # The robot pixels at most r_px rows and columns from any of the blob's.
            near = (
                (rv >= vv.min() - r_px)
                & (rv <= vv.max() + r_px)
                & (ru >= uu.min() - r_px)
                & (ru <= uu.max() + r_px)
            )
            qv, qu = rv[near], ru[near]
            cheb = np.maximum(np.abs(vv[:, None] - qv[None]), np.abs(uu[:, None] - qu[None]))
            if cheb.size and cheb.min() <= r_px:
                keep[i] = False
                removed += 1
    # 6. The carried colour from the fractions of the hole's pixels, with hysteresis.
    hole = seen[cal.gripper_hole & cal.valid]
    frac = [
        float(np.count_nonzero(hole == L.PUCK_BASE + k)) / len(hole) if len(hole) else 0.0
        for k in range(len(names))
    ]
    best = max(range(len(names)), key=lambda k: (frac[k], -k))
    carried = None
    if previous_carried in names and frac[names.index(previous_carried)] > (
        params.carry_hold_fraction
    ):
        carried = previous_carried
    elif frac[best] > params.carry_on_fraction:
        carried = names[best]
    # 7. Pucks and their clusters.
    pucks = [
        Puck(
            xy_m=b["xy"],
            colour=names[b["colour"]],
            colour_index=b["colour"],
            uv_px=b["uv"],
            area_px=b["area"],
            in_gripper=i == gripper,
        )
        for i, b in enumerate(blobs)
        if keep[i]
    ]
    return LocalMap(
        grid=grid,
        pucks=tuple(pucks),
        clusters=tuple(reference_clusters(pucks, names, params.link_distance_m)),
        carried=carried,
        hole_fraction=frac[best],
        removed_near_robot=removed,
        colours=names,
    )


def reference_segment(image_bgr: np.ndarray, palette) -> np.ndarray:
    """Colour classes per pixel: in any of a class's HSV ranges, eroded by its radius,
    robot and obstacle components below their minimum area dropped; pucks win over
    robots, and robots over obstacles."""
    h, w = image_bgr.shape[:2]
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    lin = w / palette.reference_size[0]
    out = np.full((h, w), L.FLOOR, np.uint8)
    for cls in (palette.obstacle, palette.robot, *reversed(palette.pucks)):
        mask = np.zeros((h, w), bool)
        for lo, hi in cls.hsv_ranges:
            mask |= np.all((hsv >= lo) & (hsv <= hi), axis=2)
        r = round(cls.erode_px * lin)
        if r:
            padded = np.pad(mask, r)
            eroded = np.ones_like(mask)
            for dv in range(2 * r + 1):
                for du in range(2 * r + 1):
                    eroded &= padded[dv : dv + h, du : du + w]
            mask = eroded
        min_area = cls.min_area_px * lin**2
        if not L.is_puck_label(cls.label) and min_area > 1:
            _, comp = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
            area = np.bincount(comp.ravel())  # pixels per component (0: not in the mask)
            mask &= area[comp] >= min_area
        out[mask] = cls.label
    return out


# --------------------------------------------------------------------------- comparison


def assert_same_map(got: LocalMap, want: LocalMap) -> None:
    assert got.colours == want.colours
    assert np.array_equal(got.grid.labels, want.grid.labels)
    assert (got.grid.cell_m, got.grid.x_min_m, got.grid.y_max_m) == (
        want.grid.cell_m,
        want.grid.x_min_m,
        want.grid.y_max_m,
    )
    assert [(p.colour, p.colour_index, p.area_px, p.in_gripper) for p in got.pucks] == [
        (p.colour, p.colour_index, p.area_px, p.in_gripper) for p in want.pucks
    ]
    # Exact ground points; centroids to the last bits (the batch computes them in a
    # stacked view whose row offset it subtracts again).
    assert [p.xy_m for p in got.pucks] == [p.xy_m for p in want.pucks]
    for p, q in zip(got.pucks, want.pucks, strict=True):
        assert p.uv_px == pytest.approx(q.uv_px, abs=1e-9)
    assert [(c.colour, c.colour_index, c.size, c.members, c.degrees) for c in got.clusters] == [
        (c.colour, c.colour_index, c.size, c.members, c.degrees) for c in want.clusters
    ]
    assert [c.contains_gripper for c in got.clusters] == [c.contains_gripper for c in want.clusters]
    for c, d in zip(got.clusters, want.clusters, strict=True):
        assert c.centroid_m == pytest.approx(d.centroid_m, abs=1e-12)
    assert got.carried == want.carried
    assert got.hole_fraction == want.hole_fraction
    assert got.removed_near_robot == want.removed_near_robot


# --------------------------------------------------------------------------- scenes

SIZE = (160, 120)


def _ground_of_pixels(cam, size):
    w, h = size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    return cam.floor_points(np.c_[u.ravel(), v.ravel()]).reshape(h, w, 2)


def _calibration(kind: str) -> C.Calibration:
    """Test calibrations: the reference camera with a gripper hole and body (the body
    hides pixels, the hole sees the carried puck), at 160x120 and 320x240, and the
    simulator's stored calibration cut to the paper's view region."""
    if kind == "sim":
        from platforms.pybullet_sim.cameras import ViewRegion, restrict
        from platforms.pybullet_sim.sim import default_calibration_path

        return restrict(C.load(default_calibration_path()), ViewRegion())
    size = {"ref160": SIZE, "ref320": (320, 240)}[kind]
    cam = S.reference_camera(size)
    uv, xy = S.grid_clicks(cam, quantize=False)
    g = _ground_of_pixels(cam, size)
    with np.errstate(invalid="ignore"):
        d = np.hypot(g[..., 0] - 0.0612, g[..., 1])
    return C.fit(
        uv,
        xy,
        size,
        gripper_hole=d < 0.025,
        gripper_body=(d >= 0.025) & (d < 0.04),
        max_range_m=0.5,
    )


CALIBRATIONS = {k: _calibration(k) for k in ("ref160", "ref320", "sim")}
PALETTE = load_palette(visionmap.builtin_palette_path("sim"))


def random_scene(rng: np.random.Generator, cal: C.Calibration, n_col: int) -> np.ndarray:
    """A label image of pucks, fragments, robots and walls, with junk where the floor
    is not seen."""
    w, h = cal.image_size
    g = cal.lut.reshape(-1, 2).astype(float)
    ok = np.isfinite(g[:, 0])
    gx = np.where(ok, g[:, 0], 1e3)
    gy = np.where(ok, g[:, 1], 1e3)
    lab = np.full(h * w, L.FLOOR, np.uint8)
    if rng.random() < 0.5:
        lab[gx > rng.uniform(0.25, 0.5)] = L.OBSTACLE
    colours = list(range(n_col)) + [n_col]  # a label beyond the palette now and then
    centres = []
    for _ in range(int(rng.integers(0, 12))):
        if rng.random() < 0.3 and centres:  # a puck close to (or touching) another one
            cx, cy = centres[int(rng.integers(len(centres)))]
            a = rng.uniform(0, 2 * np.pi)
            d = rng.uniform(0.03, 0.1)
            x, y = cx + d * np.cos(a), cy + d * np.sin(a)
        else:  # anywhere, also cut by the edge of the view
            x, y = rng.uniform(0.0, 0.55), rng.uniform(-0.45, 0.45)
        centres.append((x, y))
        k = (
            colours[int(rng.integers(len(colours)))]
            if rng.random() < 0.1
            else int(rng.integers(n_col))
        )
        r = rng.choice([0.021, 0.021, rng.uniform(0.003, 0.021)])
        disc = np.hypot(gx - x, gy - y) < r
        if rng.random() < 0.15:  # a crescent: its centroid may fall off the floor
            disc &= np.hypot(gx - x - r * 0.6, gy - y) >= r * 0.8
        lab[disc] = L.PUCK_BASE + k
    if rng.random() < 0.5:  # a puck in the gripper, in or half out of the pocket
        x = 0.0612 + rng.uniform(-0.01, 0.04)
        y = rng.uniform(-0.02, 0.02)
        lab[np.hypot(gx - x, gy - y) < 0.021] = L.PUCK_BASE + int(rng.integers(n_col))
    for _ in range(int(rng.integers(0, 3))):  # other robots, as boxes on the floor
        x, y = rng.uniform(0.05, 0.45), rng.uniform(-0.3, 0.3)
        box = (np.abs(gx - x) < rng.uniform(0.01, 0.07)) & (
            np.abs(gy - y) < rng.uniform(0.01, 0.06)
        )
        lab[box] = L.ROBOT
    lab = lab.reshape(h, w)
    # Specks and pixel-space rectangles of any label: fragments, robot edges, view edges.
    for _ in range(int(rng.integers(0, 8))):
        v, u = int(rng.integers(h)), int(rng.integers(w))
        dv, du = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        k = [L.ROBOT, L.OBSTACLE, L.PUCK_BASE + int(rng.integers(n_col))][int(rng.integers(3))]
        lab[v : v + dv, u : u + du] = k
    if rng.random() < 0.3:  # robot pixels along the edge of the robot's own body
        edge = np.argwhere(cv2.dilate(cal.gripper_body.astype(np.uint8), np.ones((3, 3))) > 0)
        if len(edge):
            pick = edge[rng.integers(len(edge), size=int(rng.integers(1, 10)))]
            lab[pick[:, 0], pick[:, 1]] = L.ROBOT
    junk = rng.integers(0, L.PUCK_BASE + n_col + 1, (h, w)).astype(np.uint8)
    return np.where(cal.valid, lab, junk).astype(np.uint8)


_KINDS = st.sampled_from(sorted(CALIBRATIONS))
_PREVIOUS = st.sampled_from([None, "red", "green", "yellow", "nonsense"])


def _params(data) -> PerceptionParams:
    if data.draw(st.booleans()):
        return PerceptionParams()
    return PerceptionParams(
        robot_clearance_px=data.draw(st.sampled_from([0.0, 0.4, 1.0, 2.0, 3.5])),
        fragment_m=data.draw(st.sampled_from([0.0, 0.03, 0.055, 0.1])),
        fragment_area_ratio=data.draw(st.sampled_from([1.0, 2.0, 5.0])),
        gripper_fragment_m=data.draw(st.sampled_from([0.0, 0.042, 0.08])),
        cell_m=data.draw(st.sampled_from([0.01, 0.02])),
    )


# --------------------------------------------------------------------------- tests


@settings(max_examples=60, deadline=None)
@given(
    kind=_KINDS,
    seed=st.integers(0, 2**32 - 1),
    n_col=st.integers(1, 8),
    with_palette=st.booleans(),
    prev=_PREVIOUS,
    data=st.data(),
)
def test_single_image_matches_the_reference(kind, seed, n_col, with_palette, prev, data):
    cal = CALIBRATIONS[kind]
    params = _params(data)
    lab = random_scene(np.random.default_rng(seed), cal, n_col)
    pal = PALETTE.with_colours(n_col) if with_palette else None
    colours = None if with_palette else tuple(f"c{k}" for k in range(n_col))
    if prev is not None and not with_palette:
        prev = "c0" if prev == "red" else prev
    want = reference_perceive(lab, cal, pal, params=params, previous_carried=prev, colours=colours)
    got = perceive_labels(lab, cal, pal, params=params, previous_carried=prev, colours=colours)
    assert_same_map(got, want)


@settings(max_examples=40, deadline=None)
@given(
    kind=_KINDS,
    seed=st.integers(0, 2**32 - 1),
    n_robots=st.integers(1, 6),
    n_col=st.integers(1, 8),
    data=st.data(),
)
def test_batches_match_the_reference_image_by_image(kind, seed, n_robots, n_col, data):
    cal = CALIBRATIONS[kind]
    params = _params(data)
    rng = np.random.default_rng(seed)
    labs = np.stack([random_scene(rng, cal, n_col) for _ in range(n_robots)])
    pal = PALETTE.with_colours(n_col)
    prev = [data.draw(_PREVIOUS) for _ in range(n_robots)]
    want = [
        reference_perceive(lab, cal, pal, params=params, previous_carried=p)
        for lab, p in zip(labs, prev, strict=True)
    ]
    got = perceive_labels_batch(labs, cal, pal, params=params, previous_carried=prev)
    samples = labs.reshape(n_robots, -1)[:, np.flatnonzero(cal.valid)]
    got_s = perceive_samples_batch(samples, cal, pal, params=params, previous_carried=prev)
    for g, gs, wm in zip(got, got_s, want, strict=True):
        assert_same_map(g, wm)
        assert_same_map(gs, wm)


def _paint(lab: np.ndarray, palette, rng: np.random.Generator) -> np.ndarray:
    """A BGR image of a label image in the palette's display colours, with noise."""
    table = np.array([(225, 230, 232)] * 256, np.uint8)
    table[L.OBSTACLE] = palette.obstacle.display_bgr
    table[L.ROBOT] = palette.robot.display_bgr
    for c in palette.pucks:
        table[c.label] = c.display_bgr
    img = table[lab]
    noise = rng.integers(-12, 13, img.shape)
    return np.clip(img.astype(int) + noise, 0, 255).astype(np.uint8)


@settings(max_examples=25, deadline=None)
@given(kind=_KINDS, seed=st.integers(0, 2**32 - 1), n_robots=st.integers(1, 4), data=st.data())
def test_colour_images_match_the_reference(kind, seed, n_robots, data):
    """``perceive`` and ``perceive_batch`` on colour images: the reference segments each
    image and perceives the labels; for the batch, it segments only the rows that see
    the floor, as ``perceive_batch`` documents."""
    cal = CALIBRATIONS[kind]
    n_col = data.draw(st.integers(1, 8))
    pal = PALETTE.with_colours(n_col)
    rng = np.random.default_rng(seed)
    imgs = np.stack([_paint(random_scene(rng, cal, n_col), pal, rng) for _ in range(n_robots)])
    for img in imgs:
        want = reference_perceive(reference_segment(img, pal), cal, pal)
        assert np.array_equal(segment(img, pal), reference_segment(img, pal))
        assert_same_map(perceive(img, cal, pal), want)
    rows = np.flatnonzero(cal.valid.any(axis=1))
    floor_rows = slice(int(rows[0]), int(rows[-1]) + 1)
    for img, got in zip(imgs, perceive_batch(imgs, cal, pal), strict=True):
        lab = np.full(cal.valid.shape, L.UNSEEN, np.uint8)
        lab[floor_rows] = reference_segment(img[floor_rows], pal)
        assert_same_map(got, reference_perceive(lab, cal, pal))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), erode=st.integers(0, 2), min_area=st.sampled_from([0, 3, 9]))
def test_segmentation_matches_the_reference(seed, erode, min_area):
    """Erosion and minimum areas, which the sim palette does not use."""
    from dataclasses import replace

    pal = PALETTE.with_colours(3)
    pal = replace(
        pal,
        robot=replace(pal.robot, erode_px=erode, min_area_px=min_area),
        obstacle=replace(pal.obstacle, min_area_px=min_area),
        pucks=tuple(replace(c, erode_px=erode) for c in pal.pucks),
    )
    cal = CALIBRATIONS["ref160"]
    rng = np.random.default_rng(seed)
    img = _paint(random_scene(rng, cal, 3), pal, rng)
    assert np.array_equal(segment(img, pal), reference_segment(img, pal))


def test_the_scenes_hold_what_the_rules_are_about():
    """The random scenes exercise every rule: carried pucks, gripper pucks, fragments,
    pucks removed next to robots, clusters, and blobs centred off the floor."""
    cal = CALIBRATIONS["ref160"]
    rng = np.random.default_rng(0)
    counts = {"carried": 0, "gripper": 0, "removed": 0, "cluster": 0, "fragment": 0}
    for _ in range(40):
        lab = random_scene(rng, cal, 2)
        lm = reference_perceive(lab, cal, PALETTE.with_colours(2))
        counts["carried"] += lm.carried is not None
        counts["gripper"] += lm.gripper_puck is not None
        counts["removed"] += lm.removed_near_robot > 0
        counts["cluster"] += any(c.size > 1 for c in lm.clusters)
        loose = reference_perceive(
            lab, cal, PALETTE.with_colours(2), params=PerceptionParams(fragment_m=0.0)
        )
        counts["fragment"] += len(loose.pucks) > len(lm.pucks)
    assert min(counts.values()) >= 3, counts


def test_robot_pixels_in_one_view_of_a_batch_never_reach_the_next():
    """In a batch, robot pixels on one robot's last row that sees the floor remove no
    puck on the next robot's first row (the views are stacked one above the other)."""
    cal = CALIBRATIONS["ref160"]
    rows = np.flatnonzero(cal.valid.any(axis=1))
    first, last = int(rows[0]), int(rows[-1])
    a = np.full(cal.valid.shape, L.FLOOR, np.uint8)
    b = a.copy()
    c = int(np.flatnonzero(cal.valid[first])[len(np.flatnonzero(cal.valid[first])) // 2])
    assert cal.valid[last, c - 3 : c + 4].all()
    a[last, c - 3 : c + 4] = L.ROBOT
    b[first, c : c + 2] = L.puck_label(0)
    for clearance in (1.0, 2.0, 3.0, 5.0):
        params = PerceptionParams(robot_clearance_px=clearance)
        got = perceive_labels_batch(np.stack([a, b, a]), cal, PALETTE, params=params)
        for g, lab in zip(got, (a, b, a), strict=True):
            assert_same_map(g, reference_perceive(lab, cal, PALETTE, params=params))
        assert len(got[1].pucks) == 1 and got[1].removed_near_robot == 0


def test_a_blob_on_the_last_row_that_sees_the_floor():
    """The row below the last one that sees the floor does not see it: a blob on that
    last row has a neighbour off the floor, and takes its nearest pixel's ground point
    (the simulator's paper view ends above the image's bottom row)."""
    cal = CALIBRATIONS["sim"]
    rows = np.flatnonzero(cal.valid.any(axis=1))
    last = int(rows[-1])
    assert last < cal.image_size[1] - 1
    cols = np.flatnonzero(cal.valid[last])
    lab = np.full(cal.valid.shape, L.FLOOR, np.uint8)
    lab[last, cols[:2]] = L.puck_label(0)  # two pixels: the centroid is between them
    want = reference_perceive(lab, cal, PALETTE)
    assert_same_map(perceive_labels(lab, cal, PALETTE), want)
    u = (cols[0] + cols[1]) / 2
    assert want.pucks[0].xy_m == tuple(cal.lut[last, round(u)].tolist())
