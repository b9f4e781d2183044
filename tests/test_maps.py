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
