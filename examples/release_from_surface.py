"""How much a fill shrinks once its input surface lets go (measurement behind the README caveat).

Lattice fill of a sphere of 20 skin radii, then its own in.lmp re-run from object.data
without the surface (no fix wall/region) and minimised; prints the deep nearest-neighbour
distance and radius of gyration before and after.  Run: .venv/bin/python examples/release_from_surface.py
"""
import numpy as np, re
from pathlib import Path
from scipy.spatial import cKDTree
from ljworkflow import fill as F, shapes as S
from ljworkflow.engine import Simulation
from ljworkflow.particles import read_data
R = 0.001
res = F.fill(S.Sphere((0, 0, 0), 20 * R), R, 1, "lattice", out="runs/release_from_surface", overwrite=True, progress=False, ranks=1)
d = res.run_dir
deck = (d / "in.lmp").read_text()
# the same deck without the input surface: read object.data, no walls, minimise
deck = deck.replace('read_data       "grown.data"', 'read_data       "object.data"')
deck = "\n".join(l for l in deck.splitlines() if "wall/region" not in l and not l.startswith("fix_modify") and not l.startswith("region"))
deck = deck.replace('write_data      "object.data"', 'write_data      "released.data"')
lines = deck.splitlines()
pair = [l for l in lines if l.startswith(("pair_style", "pair_coeff", "pair_modify"))]
rest = [l for l in lines if l not in pair]
i = next(k for k, l in enumerate(rest) if l.startswith("read_data"))
deck = "\n".join(rest[:i] + [l for l in pair if l.startswith("pair_style")] + [rest[i]] + [l for l in pair if not l.startswith("pair_style")] + rest[i + 1:])
(d / "in.release.lmp").write_text(deck)
with Simulation(d, log="log.release.lammps") as sim:
    sim.file("in.release.lmp")
a = read_data(d / "object.data"); b = read_data(d / "released.data")
sp = res.material.extras["spacing_over_r0"] * res.material.pair(1, 1).r0
for name, m in (("held by the surface", a), ("released", b)):
    x = m.positions; dd, _ = cKDTree(x).query(x, k=2)
    rr = np.linalg.norm(x - x.mean(0), axis=1); deep = rr < 0.45 * rr.max()
    sp = dd[deep, 1].mean() if name.startswith("held") else sp
    rg = np.sqrt(((x - x.mean(0))**2).sum(1).mean())
    print(name, "deep NN (held = 1)", round(dd[deep,1].mean()/sp, 5), "radius of gyration (reduced)", round(rg, 5))
