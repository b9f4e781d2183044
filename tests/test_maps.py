"""Map geometry: one definition of cells, positions and mirroring (docs/conventions.md)."""

from __future__ import annotations

import numpy as np
import pytest

from replicate.maps import (
    MIRROR,
    cell_position,
    grid,
    map_extent,
    mirror_index,
    mirror_map,
    position_cell,
    position_cells,
)

RES = 0.02


def test_cell_centres_are_symmetric_about_the_hip():
    x, y = grid((40, 40), RES)
    assert x[0, 0] == pytest.approx(-0.39) and x[-1, 0] == pytest.approx(0.39)
    assert y[0, 0] == pytest.approx(-0.39) and (x[:, 0] == x[:, 5]).all()
    i, j = np.indices((40, 40))
    cx, cy = cell_position((i, j), (40, 40), RES)
    np.testing.assert_array_equal(cx, x)
    np.testing.assert_array_equal(cy, y)
    assert map_extent((40, 40), RES) == pytest.approx((-0.4, 0.4, -0.4, 0.4))


def test_position_to_cell_inverts_cell_to_position():
    for index in [(0, 0), (19, 20), (39, 7)]:
        assert position_cell(cell_position(index, (40, 40), RES), (40, 40), RES) == index
    with pytest.raises(ValueError, match="outside"):
        position_cell((0.5, 0.0), (40, 40), RES)
    i, j = np.indices((40, 30))
    x, y = cell_position((i, j), (40, 30), RES)
    ci, cj = position_cells(x + 0.004, y - 0.004, (40, 30), RES)
    np.testing.assert_array_equal(ci, i)
    np.testing.assert_array_equal(cj, j)
    # Beyond the border: clipped to it. With an origin: positions in another frame.
    assert tuple(map(int, position_cells(np.array(9.0), np.array(-9.0), (40, 30), RES))) == (39, 0)
    hip = (0.3, 0.1)
    oi, oj = position_cells(x + hip[0], y + hip[1], (40, 30), RES, origin=hip)
    np.testing.assert_array_equal(oi, i)
    np.testing.assert_array_equal(oj, j)


@pytest.mark.parametrize("leg", sorted(MIRROR))
def test_mirroring_flips_y_for_right_legs_and_x_for_hind_legs(leg, rng):
    h = rng.normal(size=(40, 40))
    m = mirror_map(h, leg)
    flip_x, flip_y = leg[1] == "H", leg[0] == "R"
    expected = h[::-1] if flip_x else h
    expected = expected[:, ::-1] if flip_y else expected
    np.testing.assert_array_equal(m, expected)
    np.testing.assert_array_equal(mirror_map(m, leg), h)  # its own inverse
    for index in [(3, 5), (20, 39)]:
        assert m[mirror_index(index, h.shape, leg)] == h[index]
        assert mirror_index(mirror_index(index, h.shape, leg), h.shape, leg) == index


def test_edge_pad_equals_numpy_pad():
    from replicate.maps import edge_pad

    a = np.random.default_rng(0).normal(size=(7, 5))
    a[2, 3] = np.nan
    for pad in (0, 1, 3, ((4, 3), (1, 1)), ((0, 2), (5, 0))):
        np.testing.assert_array_equal(edge_pad(a, pad), np.pad(a, pad, mode="edge"))


def _grid_map(feature, size=(70, 90), resolution=0.02, position=(1.0, 0.2), start=(17, 5)):
    """A grid_map layer built by hand from its documented conventions: the map's cell ``u`` has
    its centre at ``position + length / 2 - resolution (u + 1/2)`` and is stored at buffer
    index ``(u + start) mod size``; ``feature(x, y)`` gives the map-frame height there."""
    n0, n1 = size
    u0, u1 = np.meshgrid(np.arange(n0), np.arange(n1), indexing="ij")
    length = (n0 * resolution, n1 * resolution)
    cx = position[0] + length[0] / 2 - resolution * (u0 + 0.5)
    cy = position[1] + length[1] / 2 - resolution * (u1 + 0.5)
    layer = np.full(size, np.nan)
    layer[(u0 + start[0]) % n0, (u1 + start[1]) % n1] = feature(cx, cy)
    return layer, resolution, position, length, start


def test_a_grid_map_layer_becomes_the_hip_centred_patch():
    """A box 8 cm high around map position (1.30, -0.10) on ground at 0.05 m, in a map whose
    circular buffer has wrapped (start index (17, 5)): with the hip 0.10 m behind the box,
    heading +x, the box lies 0.10 m ahead of the patch's centre; heading +y (yaw 90 deg) it lies
    to the patch's right (-y); heights come relative to the hip; beyond the map, NaN."""
    from replicate.maps import from_grid_map, grid

    def box(x, y):
        return 0.05 + 0.08 * ((np.abs(x - 1.30) < 0.04) & (np.abs(y + 0.10) < 0.04))

    layer, res, position, length, start = _grid_map(box)
    hip = (1.20, -0.10, 0.60)
    patch = from_grid_map(layer, res, position, length, start, hip)
    x, y = grid(patch.shape, 0.02)
    # Cell centres of the patch fall on grid_map cell centres here: the patch is the feature.
    np.testing.assert_allclose(patch, box(hip[0] + x, hip[1] + y) - hip[2], atol=1e-12)
    raised = patch > -0.5
    assert np.mean(x[raised]) == pytest.approx(0.10, abs=0.011)
    assert np.mean(y[raised]) == pytest.approx(0.0, abs=0.011)
    turned = from_grid_map(layer, res, position, length, start, (*hip[:2], 0.6), yaw=np.pi / 2)
    raised = turned > -0.5
    assert np.mean(x[raised]) == pytest.approx(0.0, abs=0.011)  # across the heading
    assert np.mean(y[raised]) == pytest.approx(-0.10, abs=0.011)  # on the right
    # The same map stored without wrapping gives the same patch.
    plain = _grid_map(box, start=(0, 0))
    np.testing.assert_array_equal(from_grid_map(*plain, hip), patch)
    # Near the map's edge: the part beyond it is NaN.
    edge = from_grid_map(layer, res, position, length, start, (1.0 + 0.7 - 0.1, 0.2, 0.6))
    assert np.isnan(edge[-15:]).all() and np.isfinite(edge[:20]).all()
    with pytest.raises(ValueError, match="start_index"):
        from_grid_map(layer, res, position, length, (70, 0), hip)
    with pytest.raises(ValueError, match="does not fit"):
        from_grid_map(layer, res, position, (1.0, 1.0), start, hip)
