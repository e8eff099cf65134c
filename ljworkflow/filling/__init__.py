"""The filling stage (paper §4): a shape in, a multi-layer particle model out.

Modules by stage, each importing only those above it (one-way)::

    plan        LayerPlan, estimate, Layer (a layer in reduced units), surface measures
    accuracy    accuracy figures of a fill, acceptance against TARGETS          <- plan
    candidates  candidate sites around sources, the neighbour (clearance) tests
    walls       the boundaries: fix wall/region, wall particles and their pairs <- plan
    grow        Grower: growth from seeds, lattice seeds, sweeps                <- plan, candidates
    polish      the skin's polish: sunk skin particles, voids                   <- accuracy, candidates, grow
    release     the free minimisation a scene starts with; the released figures <- accuracy
    deposit     skin particles deposited into the hollows of a free surface
    crystal     the crystal fill: carved fcc, completed by deposit, relaxed free <- deposit, grow, release
    run         fill(), the run (FillJob), Fill, load_fill                      <- all of them

Data flow: shape + LayerPlan -> estimate -> run: Layers (reduced) -> walls -> Grower grows
grown.data -> in.lmp -> polish -> object.data -> release -> accuracy -> Fill; a crystal fill:
carved crystal -> (deposit -> grown.data -> in.lmp -> object.data) x passes -> release.
:mod:`ljworkflow.fill` is the public facade.
"""
