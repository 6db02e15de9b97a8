"""A small branch atlas shared by the atlas and neural-plan tests (about 3 s to build inline)."""

from training.atlas.build import AtlasConfig

TINY = AtlasConfig(
    intervals=[3, 3, 3],
    pad=0,
    box=[[1.0, 1.3], [0.3, 0.6], [-0.2, 0.1]],
    rounds=2,
    check_entries=30,
    heldout=10,
    seeds_per_round=2,
)
"""A small box of the passive elbow's family (64 nodes, 0.1 rad apart) where two windings' branches meet: a
switching surface inside it."""
