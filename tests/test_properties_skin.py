"""Properties of the skin extraction (paper §5.1, ljworkflow.skin) on random packings (hypothesis).

Packings: touching spheres (discs in 2D) on a close-packed lattice with random jitter, radius,
position and vacancies, cut to a random ball or box.  The voxel method's grid is anchored on the
packing's bounding box, so the skin is exactly invariant under any permutation of the particles,
any translation and any rotation mapping the grid onto itself (a cyclic exchange of the axes);
under a general rotation it is invariant up to the grid: the particles whose skin label flips
are all within two spacings of particles that are skin both ways (on a crystal: the outer layer
stays skin, the layer below may join it).  A particle whose lattice neighbourhood out to
ENCLOSED radii is complete is never skin.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from ljworkflow.errors import InvalidInput
from ljworkflow.skin import skin_mask
from properties import examples

#: A particle whose every lattice site within this many radii holds a particle is never skin:
#: a boundary voxel it touches lies within r of its centre, that voxel's unmarked neighbour within
#: r + 2 sqrt(3) h = 4.5 r (h = r), and one more radius covers that neighbour's far corner.
ENCLOSED = 6.0


def _lattice(dim: int, extent: int) -> np.ndarray:
    """Close-packed sites (fcc in 3D, hexagonal in 2D) of spacing 2, in a cube of 2 extent sites."""
    k = np.arange(-extent, extent + 1)
    if dim == 3:
        base = np.array(np.meshgrid(k, k, k, indexing="ij")).reshape(3, -1).T
        fcc = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
        return (base[:, None, :] + fcc[None]).reshape(-1, 3) * 2 * math.sqrt(2)
    base = np.array(np.meshgrid(k, k, indexing="ij")).reshape(2, -1).T.astype(float)
    return np.column_stack([2 * (base[:, 0] + 0.5 * (base[:, 1] % 2)), math.sqrt(3) * base[:, 1]])


@st.composite
def packings(draw, dim=None):
    """(positions (n, D), radius, complete (n,) bool: full lattice neighbourhood out to ENCLOSED r)."""
    dim = dim or draw(st.sampled_from([2, 3]))
    size = draw(st.floats(3.0, 7.0 if dim == 3 else 12.0))  # in radii (spacing 2)
    sites = _lattice(dim, int(size) + 2)
    ball = draw(st.booleans())
    inside = (np.linalg.norm(sites, axis=1) <= 2 * size) if ball else np.all(np.abs(sites) <= 2 * size, axis=1)
    sites = sites[inside]
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    keep = rng.random(len(sites)) >= draw(st.sampled_from([0.0, 0.0, 0.02, 0.05]))
    jitter = draw(st.floats(0.0, 0.08))
    r = draw(st.floats(1e-4, 1e2))
    pos = (sites + jitter * rng.uniform(-1, 1, sites.shape)) * r
    pos += np.asarray(draw(st.lists(st.floats(-1e3, 1e3), min_size=dim, max_size=dim))) * r
    # complete: every site of the (uncut) lattice within ENCLOSED r is present
    full = _lattice(dim, int(size) + 6)
    held = cKDTree(sites[keep]).query(full)[0] < 1e-9
    near = cKDTree(full).query_ball_point(sites[keep], ENCLOSED + 1e-9)
    complete = np.array([held[js].all() for js in near])
    assume(keep.sum() >= 8)
    return pos[keep], r, complete


@examples(15)
@given(packings(), st.data())
def test_skin_is_invariant_under_permutation_translation_and_axis_rotation(packing, data):
    pos, r, _ = packing
    mask = skin_mask(pos, r)
    assert mask.any() and not mask.all()
    perm = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1))).permutation(len(pos))
    assert np.array_equal(skin_mask(pos[perm], r), mask[perm])
    shift = np.asarray(data.draw(st.lists(st.floats(-1e3, 1e3), min_size=pos.shape[1], max_size=pos.shape[1])))
    assert np.array_equal(skin_mask(pos + shift * r, r), mask)
    cyclic = np.roll(np.arange(pos.shape[1]), 1)  # x -> y -> z -> x: a proper rotation onto the grid
    assert np.array_equal(skin_mask(pos[:, cyclic], r), mask)


@examples(10)
@given(packings(dim=3), st.integers(0, 2**32 - 1))
def test_skin_under_a_general_rotation_changes_only_next_to_the_surface_layer(packing, seed):
    pos, r, _ = packing
    mask = skin_mask(pos, r)
    rot = Rotation.random(random_state=seed)
    turned = skin_mask(rot.apply(pos), r)
    flipped = np.flatnonzero(turned != mask)
    skin = cKDTree(pos[mask & turned]) if (mask & turned).any() else None
    assume(skin is not None)
    # every particle whose label the grid changes is within two spacings of one that is skin both ways
    d, _ = skin.query(pos[flipped])
    assert np.all(d <= 4.0 * r), (len(flipped), d.max() / r if len(d) else 0)


def test_a_rotated_crystal_keeps_its_whole_outer_layer_as_skin():
    """Found exploring the rotation property (1500 examples): a perfect fcc cube turned off the
    grid gains up to 26 % more skin, all of it the layer just below the faces (one spacing from the
    skin: voxels reach it through the (100) hollows).  The outer layer itself is never lost:
    recall 1 at every rotation, precision 0.85-0.99 (aligned: 588 of 592)."""
    sites = _lattice(3, 9)
    pos = sites[np.all(np.abs(sites) <= 10, axis=1)]
    outer = np.abs(pos).max(axis=1) > 9.89
    aligned = skin_mask(pos, 1.0)
    assert (aligned & outer).sum() == outer.sum() == 588 and aligned.sum() == 592
    for seed in range(8):
        turned = skin_mask(Rotation.random(random_state=seed).apply(pos), 1.0)
        assert (turned & outer).sum() == outer.sum()  # recall 1
        assert (turned & outer).sum() / turned.sum() >= 0.85
        extra = turned & ~outer
        assert np.all(cKDTree(pos[outer]).query(pos[extra])[0] <= 2.0 + 1e-9)  # the layer just below


@examples(15)
@given(packings())
def test_an_enclosed_particle_is_never_skin(packing):
    pos, r, complete = packing
    mask = skin_mask(pos, r)
    assert not (mask & complete).any(), np.flatnonzero(mask & complete)[:5]


@pytest.mark.parametrize("kw, field", [
    (dict(voxel=math.nan), "voxel"), (dict(voxel=-1.0), "voxel"), (dict(voxel=math.inf), "voxel"),
    (dict(voxel="abc"), "voxel"), (dict(share=-0.1), "share"), (dict(share=math.nan), "share"),
    (dict(share="abc"), "share"), (dict(max_cavity=-1.0), "max_cavity"), (dict(max_cavity=math.nan), "max_cavity"),
    (dict(dimension=4), "dimension"),
])
def test_invalid_skin_arguments_are_named(kw, field):
    pos = _lattice(3, 2)
    with pytest.raises(InvalidInput) as e:
        skin_mask(pos, 1.0, **kw)
    assert e.value.field == field


@pytest.mark.parametrize("radii", [0.0, -1.0, math.nan, math.inf])
def test_invalid_radii_are_named(radii):
    with pytest.raises(InvalidInput) as e:
        skin_mask(_lattice(3, 2), radii)
    assert e.value.field == "radii"
