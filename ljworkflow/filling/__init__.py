"""The filling stage (paper §4): a shape in, a multi-layer particle model out.

Modules by stage, each importing only those above it (one-way)::

    plan        LayerPlan, estimate, Layer (a layer in reduced units), surface measures
    accuracy    accuracy figures of a fill, acceptance against TARGETS          <- plan
    candidates  candidate sites around sources, the neighbour (clearance) tests
    walls       the boundaries: fix wall/region, wall particles and their pairs <- plan
    grow        Grower: growth from seeds, lattice seeds, sweeps                <- plan, candidates
    polish      the skin's polish: sunk skin particles, voids                   <- accuracy, candidates, grow
    run         fill(), the run (FillJob), Fill, load_fill                      <- all of them

Data flow: shape + LayerPlan -> estimate -> run: Layers (reduced) -> walls -> Grower grows
grown.data -> in.lmp -> polish -> object.data -> accuracy -> Fill.  :mod:`ljworkflow.fill` is
the public facade.
"""
