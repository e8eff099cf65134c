"""Native LAMMPS pair styles of ljworkflow, built on first use (:mod:`ljworkflow.native.build`)."""
