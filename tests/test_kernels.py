"""The compiled kernels and their numpy versions give the same bits as the
numpy written out here, on random inputs and on the edge cases; the
extension is built on this kind of machine (C compiler present)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from test_probmap import _where_formula

from swarm.core import kernels
from swarm.core.grid import Grid
from swarm.core.probmap import G_RIM, imprint_values

NUMPY_IMPL = type("NumpyKernels", (), {k: staticmethod(f) for k, f in kernels.NUMPY.items()})
IMPLS = {"numpy": NUMPY_IMPL} | ({"compiled": kernels._kernels} if kernels.COMPILED else {})
HAS_CC = any(shutil.which(cc) for cc in ("cc", "gcc", "clang"))


@pytest.mark.skipif(not HAS_CC, reason="no C compiler here: the install falls back to the numpy kernels")
def test_the_compiled_kernels_are_built_and_in_use() -> None:
    assert kernels.COMPILED and kernels.law_b is kernels._kernels.law_b


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (76, 128), (131, 515)])
@pytest.mark.parametrize("unknown_share", [0.0, 0.01, 0.3, 1.0])
def test_law_b_kernel_equals_numpy(impl: str, shape: tuple[int, int], unknown_share: float) -> None:
    rng = np.random.default_rng([shape[0], shape[1], int(unknown_share * 100)])
    q = rng.random(shape)
    q[rng.random(shape) < unknown_share] = 0.5
    q[rng.random(shape) < 0.01] = np.nan  # kept as numpy keeps it
    for _ in range(3):
        expected = _where_formula(q, 0.075)
        IMPLS[impl].law_b(q, 0.075)
        assert q.tobytes() == expected.tobytes()


def _numpy_bayes(q: np.ndarray, idx: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    flat = q.copy().reshape(-1)
    v = flat[idx]
    if alpha == 1.0 and beta == 0.0:
        flat[idx] = np.where(v == 1.0, 0.5, 0.0)
    else:
        num = (1.0 - alpha) * v
        den = num + (1.0 - beta) * (1.0 - v)
        out = np.full_like(v, 0.5)
        np.divide(num, den, out=out, where=den != 0.0)
        flat[idx] = out
    return flat.reshape(q.shape)


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("alpha, beta", [(1.0, 0.0), (0.9, 0.05), (1.0, 1.0), (0.3, 0.7)])
def test_bayes_kernel_equals_numpy_with_repeats_and_negative_indices(impl: str, alpha: float, beta: float) -> None:
    rng = np.random.default_rng(3)
    q = rng.random((20, 30))
    q[rng.random(q.shape) < 0.1] = 1.0
    q[rng.random(q.shape) < 0.1] = 0.0
    idx = rng.integers(-q.size, q.size, 400)  # repeats and negative indices, as numpy takes them
    expected = _numpy_bayes(q, idx, alpha, beta)
    IMPLS[impl].bayes_no_detection(q, idx, alpha, beta)
    assert q.tobytes() == expected.tobytes()


@pytest.mark.parametrize("impl", IMPLS)
def test_bayes_kernel_refuses_a_cell_outside_the_map_and_writes_nothing(impl: str) -> None:
    q = np.full((4, 4), 0.3)
    for idx in ([1, 16], [-17]):
        with pytest.raises(IndexError):
            IMPLS[impl].bayes_no_detection(q, np.array(idx, dtype=np.intp), 0.9, 0.1)
    assert np.all(q == 0.3)


@pytest.mark.skipif(not kernels.COMPILED, reason="the compiled kernels are not built (no C compiler)")
def test_the_compiled_kernels_refuse_wrong_arrays_by_name() -> None:
    with pytest.raises(TypeError, match="q: expected"):
        kernels._kernels.law_b(np.zeros((3, 3), dtype=np.float32), 0.1)
    with pytest.raises(TypeError, match="idx: expected"):
        kernels._kernels.bayes_no_detection(np.zeros((3, 3)), np.zeros(2, dtype=np.int32), 0.9, 0.1)
    with pytest.raises((TypeError, BufferError, ValueError)):
        kernels._kernels.law_b(np.zeros((3, 4))[:, ::2], 0.1)  # not contiguous
    with pytest.raises(ValueError, match="2 dimensions"):
        kernels._kernels.law_b(np.zeros(9), 0.1)


def _numpy_imprint(grid: Grid, cx: float, cy: float, sigma_m: float) -> tuple[np.ndarray, np.ndarray]:
    radius = 3.0 * sigma_m
    sy, sx = grid.window((cx, cy), radius)
    dx = grid.centres_x[sx] - cx
    dy = grid.centres_y[sy] - cy
    d2 = np.add.outer(dy * dy, dx * dx)
    v = np.exp(-d2 / (2.0 * sigma_m * sigma_m))
    v = np.minimum(np.maximum((v - G_RIM) * 0.5 / (1.0 - G_RIM) + 0.5, 0.5), 1.0)
    return v, d2 <= radius * radius


@pytest.mark.parametrize("impl", IMPLS)
def test_imprint_kernels_equal_numpy(impl: str, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("imprint_exponent", "imprint_rescale"):
        monkeypatch.setattr(kernels, name, getattr(IMPLS[impl], name))
    grid = Grid((2560.0, 1520.0), 20.0)
    rng = np.random.default_rng(11)
    for _ in range(300):
        cx, cy = rng.uniform(-100.0, 2700.0), rng.uniform(-100.0, 1600.0)  # some windows clipped or empty
        sigma_m = float(rng.choice([0.5, 5.0, rng.uniform(1.0, 80.0)]))
        _, _, v, inside = imprint_values(grid, (cx, cy), sigma_m)
        ev, einside = _numpy_imprint(grid, cx, cy, sigma_m)
        assert v.tobytes() == ev.tobytes() and inside.tobytes() == einside.tobytes()
        assert v.shape == ev.shape and not v.flags.writeable


@pytest.mark.skipif(not kernels.COMPILED, reason="the compiled kernels are not built (no C compiler)")
def test_a_mission_on_the_numpy_kernels_gives_the_compiled_ones_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    from swarm.config import loader as scn
    from swarm.core import kalman
    from swarm.drivers.lockstep import run_inproc

    sc = scn.load(None, ["network.loss=0.3"])  # the whole default mission: it tracks from step ~400

    def rows_and_summary() -> tuple[list[dict], dict]:
        r = run_inproc(sc)
        s = r.summary()
        s.pop("wall_time_s")
        return r.recorder.rows, s

    compiled = rows_and_summary()
    for name, f in kernels.NUMPY.items():
        monkeypatch.setattr(kernels, name, f)
    monkeypatch.setattr(kernels, "footprint_cells_compiled", None)
    monkeypatch.setattr(kalman, "_c_predict", kalman._predict)
    monkeypatch.setattr(kalman, "_c_update", kalman._update)
    on_numpy = rows_and_summary()
    assert on_numpy == compiled and len(compiled[0]) == 1000
    assert compiled[1]["metrics"]["tracked_fraction_mean"] > 0  # the tracker ran


@pytest.mark.parametrize("impl", IMPLS)
def test_the_footprint_window_is_the_cells_whose_centres_the_camera_sees(impl: str) -> None:
    """On random poses (tilted, panned, near the map's edges, on cell
    boundaries), the kernel's cells are exactly those ``camera.seen`` says
    of every cell centre of the map, in order."""
    from swarm.core import camera

    grid = Grid((600.0, 400.0), 20.0)
    cx, cy = np.meshgrid(grid.centres_x, grid.centres_y)
    centres = np.column_stack([cx.ravel(), cy.ravel()])
    rng = np.random.default_rng(11)
    sizes = []
    for i in range(300):
        pose = camera.CameraPose(float(rng.uniform(-50, 650)), float(rng.uniform(-50, 450)), float(rng.uniform(40, 300)),
                                 float(rng.uniform(-4, 4)), float(rng.uniform(-3, 3)) if i % 2 else 0.0,
                                 float(rng.uniform(0, 1.3)) if i % 3 else 0.0)
        if i % 5 == 0:  # on cell boundaries, axis-aligned: the ties
            pose = camera.CameraPose(round(pose.x_m, -1), round(pose.y_m, -1), pose.h_m, 0.0, 0.0, 0.0)
        fov_rad, range_m = float(rng.uniform(0.3, 1.6)), float(rng.uniform(50, 500))
        radius = camera.ground_radius_m(pose.h_m, range_m)
        expected = np.flatnonzero(camera.seen(centres, pose, fov_rad, range_m))
        if radius <= 0.0:
            assert expected.size == 0
            continue
        sy, sx = grid.window((pose.x_m, pose.y_m), radius)
        coef = camera._coefficients(pose, fov_rad, range_m)
        dx, dy = grid.centres_x[sx] - pose.x_m, grid.centres_y[sy] - pose.y_m
        out = np.full(dx.size * dy.size + 3, -7, dtype=np.intp)
        n = IMPLS[impl].footprint_window(coef, dx, dy, sy.start * grid.nx + sx.start, grid.nx, out)
        assert out[:n].tolist() == expected.tolist(), (i, pose)
        assert (out[n:] == -7).all()  # nothing written past the count
        sizes.append(n)
    assert min(sizes) == 0 and max(sizes) > 100  # views off the map and wide ones were both tried


@pytest.mark.skipif(not kernels.COMPILED, reason="the compiled kernels are not built (no C compiler)")
def test_the_compiled_footprint_call_gives_the_python_paths_cells(monkeypatch: pytest.MonkeyPatch) -> None:
    """``camera.footprint_cells`` in one compiled call and on the Python path
    (window, coefficients, the window kernel): the same cells, in order, on
    random poses (tilted, panned, near and past the map's edges, on cell
    boundaries) and on the default map's grid."""
    from swarm.core import camera

    rng = np.random.default_rng(23)
    sizes = []
    for grid in (Grid((600.0, 400.0), 20.0), Grid((2560.0, 1520.0), 20.0), Grid((500.0, 300.0), 7.0)):
        w, h = grid.size_m
        for i in range(400):
            pose = camera.CameraPose(float(rng.uniform(-400, w + 400)), float(rng.uniform(-400, h + 400)),
                                     float(rng.uniform(40, 320)), float(rng.uniform(-7, 7)),
                                     float(rng.uniform(-3, 3)) if i % 2 else 0.0, float(rng.uniform(0, 1.4)) if i % 3 else 0.0)
            if i % 5 == 0:  # on cell boundaries, axis-aligned: the ties
                pose = camera.CameraPose(round(pose.x_m, -1), round(pose.y_m, -1), pose.h_m, 0.0, 0.0, 0.0)
            fov_rad, range_m = float(rng.uniform(0.3, 1.6)), float(rng.uniform(30, 600))
            compiled = camera.footprint_cells(grid, pose, fov_rad, range_m)
            with monkeypatch.context() as mp:
                mp.setattr(kernels, "footprint_cells_compiled", None)
                python = camera.footprint_cells(grid, pose, fov_rad, range_m)
            assert compiled.dtype == python.dtype and compiled.tolist() == python.tolist(), (grid.size_m, i, pose)
            sizes.append(compiled.size)
    assert sizes.count(0) > 50 and max(sizes) > 1000  # views off the map (or out of range) and wide ones


@pytest.mark.skipif(not kernels.COMPILED, reason="the compiled kernels are not built (no C compiler)")
def test_the_footprint_kernel_refuses_an_output_too_small_and_wrong_types() -> None:
    coef, d = np.zeros((3, 5, 1)), np.zeros(4)
    with pytest.raises(ValueError, match="room for 16"):
        kernels._kernels.footprint_window(coef, d, d, 0, 4, np.zeros(15, dtype=np.intp))
    with pytest.raises(TypeError, match="out: expected"):
        kernels._kernels.footprint_window(coef, d, d, 0, 4, np.zeros(16, dtype=np.int32))
    with pytest.raises(TypeError, match="dx: expected"):
        kernels._kernels.footprint_window(coef, d.astype(np.float32), d, 0, 4, np.zeros(16, dtype=np.intp))


def _segment_case(rng: np.random.Generator, trial: int) -> tuple:
    """A goal vector's segments somewhere on or off a map, a map with some 0.5 (ties) and zeros, a mask or none."""
    import math

    from swarm.core.guidance import Segments

    grid = Grid((float(rng.choice([2560.0, 333.0])), float(rng.choice([1520.0, 700.0]))), float(rng.choice([20.0, 7.0])))
    segs = Segments.build(float(rng.uniform(10, 200)), float(rng.uniform(250, 700)),
                          math.radians(float(rng.uniform(10, 60))), float(rng.uniform(4, 40)))
    head = float(rng.uniform(-4, 4))
    rot = np.array([[math.cos(head), math.sin(head)], [-math.sin(head), math.cos(head)]])
    world = segs.points @ rot + rng.uniform(-400, 3000, 2)
    q = rng.random(grid.shape) * (rng.random(grid.shape) < 0.7)
    if trial % 3 == 0:
        q[:] = 0.5
    mask = None if trial % 2 else (rng.random(grid.shape) < 0.5).astype(float)
    return world, q, mask, grid


def _naive_segment_sums(world: np.ndarray, q: np.ndarray, mask: np.ndarray | None, grid: Grid) -> tuple:
    """The segment sums point by point in plain Python: the map's value (times the mask) at each point on the map."""
    import math

    scores, sums = [], []
    for seg in world.tolist():
        total = 0.0
        for x, y in seg:
            if 0.0 <= x < grid.size_m[0] and 0.0 <= y < grid.size_m[1]:
                iy = min(math.floor(y / grid.cell_m), grid.ny - 1)
                ix = min(math.floor(x / grid.cell_m), grid.nx - 1)
                total += float(q[iy, ix]) * (1.0 if mask is None else float(mask[iy, ix]))
        scores.append(total)
        sums.append([math.fsum(p[0] for p in seg), math.fsum(p[1] for p in seg)])
    return np.array(scores), np.array(sums)


@pytest.mark.parametrize("impl", IMPLS)
def test_the_segment_sums_kernel_equals_numpy(impl: str) -> None:
    """The goal vector's reductions (numpy's pairwise sum of each segment's
    samples, the points' sequential sums) bit for bit, on segments of 8 to
    thousands of points (numpy's pairwise blocks and its recursion), on the
    map, across its edge and off it."""
    rng = np.random.default_rng(3)
    points, off_map = set(), 0
    for trial in range(300):
        world, q, mask, grid = _segment_case(rng, trial)
        got, want = (np.empty(5), np.empty((5, 2))), (np.empty(5), np.empty((5, 2)))
        IMPLS[impl].segment_sums(world, q, mask, grid.cell_m, *grid.size_m, *got)
        kernels.NUMPY["segment_sums"](world, q, mask, grid.cell_m, *grid.size_m, *want)
        assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes(), trial
        if trial < 60:  # and both are the sums they name (a point at a time, to rounding)
            naive = _naive_segment_sums(world, q, mask, grid)
            assert np.allclose(got[0], naive[0], rtol=1e-12, atol=1e-12), trial
            assert np.allclose(got[1], naive[1], rtol=1e-12, atol=1e-9), trial
        points.add(world.shape[1])
        off_map += bool(((world < 0) | (world[..., :1] >= grid.size_m[0])).any())
    assert min(points) < 128 < max(points) and off_map > 30


@pytest.mark.skipif(not kernels.COMPILED, reason="the compiled kernels are not built (no C compiler)")
def test_the_segment_kernel_refuses_wrong_shapes_and_longer_segments_go_to_numpy() -> None:
    q, five = np.zeros((4, 4)), np.empty(5)
    with pytest.raises(ValueError, match="segment_sums: world"):
        kernels._kernels.segment_sums(np.zeros((5, 3, 2)), q, None, 1.0, 4.0, 4.0, five, np.empty((4, 2)))
    with pytest.raises(ValueError, match="mask like q"):
        kernels._kernels.segment_sums(np.zeros((5, 3, 2)), q, np.zeros((3, 3)), 1.0, 4.0, 4.0, five, np.empty((5, 2)))
    with pytest.raises(TypeError, match="world: expected"):
        kernels._kernels.segment_sums(np.zeros((5, 3, 2), np.float32), q, None, 1.0, 4.0, 4.0, five, np.empty((5, 2)))
    n = kernels.SEGMENT_POINTS_C + 1  # numpy's buffer would chunk such a row: the numpy version runs
    world = np.random.default_rng(1).uniform(0.0, 4.0, (5, n, 2))
    with pytest.raises(ValueError, match="1..8192 points"):
        kernels._kernels.segment_sums(world, q + 0.3, None, 1.0, 4.0, 4.0, five, np.empty((5, 2)))
    got, want = (np.empty(5), np.empty((5, 2))), (np.empty(5), np.empty((5, 2)))
    kernels.segment_sums(world, q + 0.3, None, 1.0, 4.0, 4.0, *got)
    kernels.NUMPY["segment_sums"](world, q + 0.3, None, 1.0, 4.0, 4.0, *want)
    assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()
