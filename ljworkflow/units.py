"""Unit scales between the user's SI quantities and LAMMPS reduced ``units lj``.

Decks run in ``units lj``: one length unit is ``Scales.length`` metres, one energy unit
``Scales.energy`` joules, one mass unit ``Scales.mass`` kilograms.  Reduced numbers are of
order one, which keeps LAMMPS's absolute tolerances (region and lattice epsilons,
neighbour skins) meaningful whatever the object's size.  Everything derived -- time,
velocity, force, pressure -- follows from these three.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .errors import InvalidInput


@dataclass(frozen=True)
class Scales:
    """SI value of one LAMMPS ``lj`` unit of length (m), energy (J) and mass (kg)."""

    length: float = 1.0
    energy: float = 1.0
    mass: float = 1.0
    dimension: int = 3

    def __post_init__(self):
        for name in ("length", "energy", "mass"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InvalidInput(f"Scales.{name}", v, "must be a finite positive SI value")
        if self.dimension not in (2, 3):
            raise InvalidInput("Scales.dimension", self.dimension, "must be 2 or 3")

    @property
    def time(self) -> float:
        """s per LAMMPS time unit: tau = L sqrt(M / E)."""
        return self.length * math.sqrt(self.mass / self.energy)

    @property
    def velocity(self) -> float:
        return self.length / self.time

    @property
    def acceleration(self) -> float:
        return self.length / self.time**2

    @property
    def force(self) -> float:
        return self.energy / self.length

    @property
    def pressure(self) -> float:
        """Pa (3D) or N/m (2D) per LAMMPS pressure unit: energy / length**dimension."""
        return self.energy / self.length**self.dimension

    @property
    def density(self) -> float:
        """kg/m^3 (3D) or kg/m^2 (2D) per LAMMPS mass density unit."""
        return self.mass / self.length**self.dimension

    def to_dict(self) -> dict:
        d = asdict(self)
        d.update(time=self.time, velocity=self.velocity, force=self.force, pressure=self.pressure)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Scales":
        return cls(length=d["length"], energy=d["energy"], mass=d["mass"], dimension=d.get("dimension", 3))

    def comment_block(self) -> str:
        """Lines for the top of a deck: what one reduced unit is in SI."""
        return "\n".join(
            f"# 1 {k} unit = {fmt(v)} {u}"
            for k, v, u in (
                ("length", self.length, "m"),
                ("energy", self.energy, "J"),
                ("mass", self.mass, "kg"),
                ("time", self.time, "s"),
                ("pressure", self.pressure, "Pa" if self.dimension == 3 else "N/m"),
            )
        )


def fmt(x: float) -> str:
    """Round-trip (shortest exact) text of a float, the only way numbers enter a deck."""
    x = float(x)
    if not math.isfinite(x):
        raise InvalidInput("number", x, "a deck value must be finite")
    return repr(x)
