"""region_mesh: the isosurface of a carriable-mass volume is clipped to the grid's box, closed, and
inside the box it is marching cubes' surface of the grid itself."""

import numpy as np
import pytest
from skimage.measure import marching_cubes

from capacity_maps.map_plots import region_mesh

STEP = 0.2
AXES = (np.linspace(0.0, 1.0, 6), np.linspace(-0.4, 0.4, 5), np.linspace(0.1, 0.7, 4))


def _edges(faces):
    """{undirected edge: how many faces use it}."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return counts


def _volume_and_area(verts, faces):
    a, b, c = (verts[faces[:, k]] for k in range(3))
    volume = abs(np.einsum('ij,ij->i', a, np.cross(b, c)).sum()) / 6.0
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()
    return volume, area


def _inside_box(verts, axes):
    lo = np.array([a[0] for a in axes])
    hi = np.array([a[-1] for a in axes])
    return np.all(verts >= lo - 1e-9) and np.all(verts <= hi + 1e-9)


def test_all_inside_is_the_grids_box_closed():
    x = np.linspace(0.0, 1.0, 6)
    verts, faces = region_mesh(np.full((6, 6, 6), 20.0), (x, x, x), 12.0)
    assert verts.min(axis=0) == pytest.approx([0.0] * 3, abs=1e-12)
    assert verts.max(axis=0) == pytest.approx([1.0] * 3, abs=1e-12)
    on_a_face = np.any((np.abs(verts) < 1e-12) | (np.abs(verts - 1.0) < 1e-12), axis=1)
    assert on_a_face.all()
    assert np.all(_edges(faces) == 2)          # closed: every edge between two faces
    volume, area = _volume_and_area(verts, faces)
    assert volume == pytest.approx(1.0, rel=1e-9)
    assert area == pytest.approx(6.0, rel=1e-9)


def _ball(centre, radius, axes):
    g = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1)
    return 20.0 * (radius - np.linalg.norm(g - np.asarray(centre), axis=-1))


@pytest.mark.parametrize('centre, radius', [((0.1, 0.0, 0.3), 0.45),   # cut by three faces
                                            ((0.5, 0.0, 0.4), 0.25),   # inside the box
                                            ((1.0, 0.4, 0.7), 0.5)])   # in a corner
def test_partial_region_is_marching_cubes_inside_and_capped_at_the_box(centre, radius):
    vol = _ball(centre, radius, AXES)
    level = 1.0
    verts, faces = region_mesh(vol, AXES, level)
    assert _inside_box(verts, AXES)
    assert np.all(_edges(faces) == 2)
    # the oracle: skimage on the unpadded grid, in metres
    ov, _, _, _ = marching_cubes(vol, level=level, spacing=(STEP, STEP, STEP), allow_degenerate=False)
    ov = ov + np.array([a[0] for a in AXES])
    lo = np.array([a[0] for a in AXES])
    hi = np.array([a[-1] for a in AXES])

    def nearest(a, b):
        """Distance from each row of a to the nearest row of b (m)."""
        return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1).min(axis=1)

    # marching cubes works in float32 index space: 1e-6 m is its resolution on a 0.2 m grid
    assert nearest(ov, verts).max() < 1e-6       # every marching-cubes vertex is on the surface
    strictly_inside = np.all((verts > lo + 1e-9) & (verts < hi - 1e-9), axis=1)
    assert nearest(verts[strictly_inside], ov).max() < 1e-6   # and inside the box no other
    capped = ~strictly_inside
    assert capped.any() == (vol[0].max() >= level or vol[-1].max() >= level
                            or vol[:, 0].max() >= level or vol[:, -1].max() >= level
                            or vol[:, :, 0].max() >= level or vol[:, :, -1].max() >= level)


def test_nan_is_outside_and_nothing_reached_is_none():
    x = np.linspace(0.0, 1.0, 6)
    vol = np.full((6, 6, 6), np.nan)
    assert region_mesh(vol, (x, x, x), 12.0) is None
    vol[2:4, 2:4, 2:4] = 20.0
    verts, faces = region_mesh(vol, (x, x, x), 12.0)
    assert _inside_box(verts, (x, x, x))
    assert np.all(_edges(faces) == 2)
    assert np.all(verts.min(axis=0) > 0.2) and np.all(verts.max(axis=0) < 0.8)
