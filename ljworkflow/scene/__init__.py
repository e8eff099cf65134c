"""Deformation scenes (paper §4.1, §6): gravity, floors and plates, damping, volume change.

The stage in modules, in the order the data flows::

    spec      Scene and its parts (plain frozen records, SI, checked), TOML, built-in scenes
    objects   the object and its material: a fill run directory or a built-in fcc ball / cube
    deck      the deck context in reduced units and the SI figures; the deck text
    restarts  the run directory's restart files and the resume deck
    subdivision  the adaptive subdivision event (paper §4.1.1, corrected rule R / n^(1/D))
    cut       a cut's between-segments subdivision in this process, and its figures
    run       prepare a run directory, run it (in-process or mpirun), drop

Units: the scene's quantities are SI; decks run in ``units lj`` with the material's scales.
Kinds: ``drop`` (floor, optional release phase), ``fall`` (gravity only), ``compress`` (two
plates), ``indent`` (a rigid sphere into the top, the base glued), ``volume`` (r0 -> r0' for a volume ratio), ``relax`` (damped relaxation), ``cut`` (a blade through
the object, with or without subdivision).
``ljworkflow.scenes`` re-exports the public names.
"""
