"""Adaptive subdivision (paper §4.1.1, corrected): the rule, conservation at every event, ids,
the stop at the skin and the refusals, on released two-layer fills (3D block, 2D rectangle)."""

from dataclasses import replace

import numpy as np
import pytest

from ljworkflow import fill, shapes
from ljworkflow.errors import InvalidInput
from ljworkflow.particles import ball_measure
from ljworkflow.scene import subdivision as sd
from ljworkflow.targets import derive

TOL = 1e-12


def _released(f):
    m = (f.released if f.released is not None else f.model).to_reduced(f.material.scales)
    rng = np.random.default_rng(3)  # moving particles: momentum and kinetic energy are then tested
    return replace(m, velocities=rng.normal(scale=0.05, size=(len(m), 3)) * ([1, 1, 1] if m.dimension == 3
                                                                             else [1, 1, 0])), f.material


@pytest.fixture(scope="module")
def block(tmp_path_factory):
    f = fill.fill(shapes.Block(lo=(-6e-3, -6e-3, -4e-3), hi=(6e-3, 6e-3, 4e-3)), radius=0.5e-3, layers=2,
                  out=tmp_path_factory.mktemp("fill") / "block", progress=False)
    return _released(f)


@pytest.fixture(scope="module")
def rectangle(tmp_path_factory):
    pg = shapes.Polygon(np.array([[0, 0], [24, 0], [24, 16], [0, 16]]) * 0.5e-3)
    f = fill.fill(pg, radius=0.5e-3, layers=2, out=tmp_path_factory.mktemp("fill2") / "rect", progress=False)
    return _released(f)


@pytest.mark.parametrize("dimension, n", [(3, 8), (2, 4)])
def test_rule_conserves_volume_with_the_root_not_the_paper_quotient(dimension, n):
    mat = derive((0.5e-3, 1e-3), young=3e5, dimension=dimension)
    child, count = sd.rule(mat, 2)
    assert (child, count) == (1, n)
    R = mat.radii[1]
    corrected, printed = R / count ** (1 / dimension), R / (count * dimension)  # R / n^(1/D) vs the paper's R / nD
    assert corrected == pytest.approx(mat.radii[0], rel=1e-15)
    assert count * ball_measure(corrected, dimension) == pytest.approx(ball_measure(R, dimension), rel=1e-14)
    kept = count * ball_measure(printed, dimension) / ball_measure(R, dimension)
    assert kept == pytest.approx(count ** (1 - dimension) * dimension ** -dimension, rel=1e-12)
    assert kept < 0.07  # the printed rule keeps 6 % (2D) or 0.06 % (3D) of the volume
    assert sd.rule(mat, 1) is None  # the skin is not subdivided


def test_rule_refuses_a_layer_ratio_whose_power_is_not_whole():
    mat = derive((0.5e-3, 0.75e-3), young=3e5)  # 1.5^3 = 3.375 children
    with pytest.raises(InvalidInput, match="whole"):
        sd.rule(mat, 2)


@pytest.mark.parametrize("dimension", [2, 3])
@pytest.mark.parametrize("packing", ["cubic", "close"])
def test_cluster_is_centred_and_touching(dimension, packing):
    n = 8 if dimension == 3 else 4
    c = sd.cluster(n, dimension, packing)
    assert np.abs(c.mean(axis=0)).max() < 1e-15
    d = np.linalg.norm(c[:, None] - c[None], axis=-1) + 9 * np.eye(n)
    assert d.min() == pytest.approx(1.0, rel=1e-12)  # unit spacing: children at their pair's contact


def _each_event(model, material, parents):
    """Subdivide one parent at a time; the conservation errors of every event."""
    errors = []
    for p in parents:
        res = sd.subdivide(model, [p], material, relax=10)
        assert len(res.events) == 1, res.refused
        errors.append(res.conservation)
        model = res.model
    return model, errors


@pytest.mark.parametrize("which", ["block", "rectangle"])
def test_every_event_conserves_mass_momentum_kinetic_energy_volume(which, request):
    model, material = request.getfixturevalue(which)
    kernel = model.ids[model.types == 2][:2 if model.dimension == 3 else 4]
    out, errors = _each_event(model, material, kernel)
    for e in errors:
        assert max(e.values()) < TOL, e
    n = 8 if model.dimension == 3 else 4
    assert len(out) == len(model) + (n - 1) * len(kernel)
    # and over the whole sequence, from the arrays themselves
    assert out.masses.sum() == pytest.approx(model.masses.sum(), rel=TOL)
    P0, P1 = (model.masses[:, None] * model.velocities).sum(0), (out.masses[:, None] * out.velocities).sum(0)
    assert np.linalg.norm(P1 - P0) < TOL * (model.masses * np.linalg.norm(model.velocities, axis=1)).sum()
    ke = lambda m: 0.5 * (m.masses * (m.velocities**2).sum(1)).sum()  # noqa: E731
    assert ke(out) == pytest.approx(ke(model), rel=TOL)
    vol = lambda m: ball_measure(m.radii, m.dimension).sum()  # noqa: E731
    assert vol(out) == pytest.approx(vol(model), rel=TOL)


def test_children_ids_are_deterministic_and_follow_the_largest_id(block):
    model, material = block
    parents = model.ids[model.types == 2][[5, 1]]
    a = sd.subdivide(model, parents, material, relax=20)
    b = sd.subdivide(model, parents[::-1], material, relax=20)
    top = int(model.ids.max())
    assert [e.parent for e in a.events] == sorted(parents.tolist())  # increasing parent id
    assert [c for e in a.events for c in e.children] == list(range(top + 1, top + 17))
    np.testing.assert_array_equal(a.model.ids, b.model.ids)
    np.testing.assert_array_equal(a.model.positions, b.model.positions)
    assert set(parents).isdisjoint(a.model.ids)
    kids = np.isin(a.model.ids, a.events[0].children)
    assert np.all(a.model.types[kids] == 1)
    np.testing.assert_allclose(a.model.positions[kids].mean(0), model.positions[model.ids == parents.min()][0],
                               atol=0.3)  # the cluster stays on its parent (the relaxation moves it little)


def test_repeated_subdivision_stops_at_the_skin(block):
    model, material = block
    first = sd.subdivide(model, model.ids[model.types == 2][:1], material, relax=20)
    again = sd.subdivide(first.model, first.events[0].children, material)
    assert not again.events
    assert [r.reason for r in again.refused] == ["smallest type"] * 8
    assert again.model is first.model


def test_a_parent_without_room_is_refused_and_left_as_it_was(block):
    model, material = block
    k = model.ids[model.types == 2][:1]
    strict = sd.subdivide(model, k, material, min_gap=0.999, relax=5)  # no cluster gets every pair to r0
    assert not strict.events and strict.refused[0].reason == "no room"
    assert 0.7 < strict.refused[0].gap < 0.999
    np.testing.assert_array_equal(strict.model.positions, model.positions)
    walled = sd.subdivide(model, k, material, tool=lambda p: np.full(len(p), -1.0))  # inside a tool everywhere
    assert walled.refused[0].reason == "no room" and not walled.events
    # a tool face through the parent's centre: half of any cluster centred there would be in it
    x0 = model.positions[model.ids == k[0]][0, 0]
    faced = sd.subdivide(model, k, material, tool=lambda p: p[:, 0] - x0)
    assert faced.refused[0].reason == "no room" and not faced.events
    # the same face one parent radius away leaves room
    R = model.radii[model.ids == k[0]][0]
    assert sd.subdivide(model, k, material, tool=lambda p: p[:, 0] - (x0 - 2.5 * R), relax=10).events


def test_the_orientation_search_and_relaxation_lower_the_energy_jump(block):
    model, material = block
    k = model.ids[model.types == 2][:2]
    plain = sd.subdivide(model, k, material, rotations=1, scales=(1.0,), relax=0, min_gap=0.5)
    searched = sd.subdivide(model, k, material, relax=0, min_gap=0.5)
    relaxed = sd.subdivide(model, k, material, min_gap=0.5)
    jump = lambda r: np.array([e.energy_jump for e in r.events])  # noqa: E731
    assert len(plain.events) == len(searched.events) == len(relaxed.events) == 2
    assert np.all(jump(searched) <= jump(plain) + 1e-9)
    assert np.all(jump(relaxed) < 0.5 * jump(searched))
    # without relaxation the jump is the placed cluster's own
    np.testing.assert_allclose(jump(searched), [e.energy_jump_placed for e in searched.events], rtol=1e-9)


def test_near_tool_states_the_distance(block):
    model, _ = block
    plane = lambda p: p[:, 0] - 0.0  # noqa: E731 - the tool: x < 0
    ids = sd.near_tool(model, plane, 0.5)
    gap = model.positions[:, 0] - model.radii
    np.testing.assert_array_equal(ids, np.sort(model.ids[gap < 0.5]))
