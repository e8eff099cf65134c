"""examples/figures: one script per paper figure; the fast ones run here, the drops are slow."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ljworkflow import shapes
from ljworkflow.fill import load_fill

FIGURES = Path(__file__).resolve().parents[1] / "examples" / "figures"


def _example(name):
    spec = importlib.util.spec_from_file_location(name, FIGURES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_figure1_layers_from_the_surface_inwards(tmp_path):
    v = _example("figure1_multilayer_2d").main(tmp_path)
    f = load_fill(tmp_path / "fill")
    assert f.plan.layers >= 2 and len(v["per_layer"]) == f.plan.layers and all(n > 0 for n in v["per_layer"])
    # figure 1's structure: small particles at the surface, the big ones inside, each layer's
    # centres deeper than the one outside it; the kernel's behind its separation (the fill puts
    # them a radius deeper still, the release moves them less than that)
    depth = shapes.read_shape(FIGURES.parent / "shapes" / "plate_with_holes.json").depth(f.released.positions)
    medians = [float(np.median(depth[f.released.types == k + 1])) for k in range(f.plan.layers)]
    assert medians == sorted(medians)
    assert depth[f.released.types == f.plan.layers].min() > f.plan.depths[-1]
    with Image.open(tmp_path / "figure1.png") as im:
        assert im.size == (900, 760)


@pytest.mark.slow
def test_figure5_mesh_encloses_the_cube(tmp_path):
    r = _example("figure5_cube_with_holes").main(tmp_path)
    assert r["watertight"] and abs(r["mesh_volume_ratio"] - 1) < 0.1
    assert (tmp_path / "figure5.png").stat().st_size > 20_000


@pytest.mark.slow
def test_figures6_7_plastic_flattens_elastic_recovers(tmp_path):
    f = _example("figure6_7_drops").main(tmp_path)
    assert f["plastic"]["recovery_rmsd_ratio"] > f["elastic"]["recovery_rmsd_ratio"]
    assert (tmp_path / "figure6.gif").exists() and (tmp_path / "figure7.gif").exists()
