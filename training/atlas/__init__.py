"""The branch atlas of a task family (work in progress): the canonical families (:mod:`training.atlas.family`),
branch growth by continuation (:mod:`training.atlas.grow`), the build on the process pool or Ray
(:mod:`training.atlas.build`), storage (:mod:`training.atlas.store`) and the coverage of a held-out suite
(:mod:`training.atlas.coverage`); ``python -m training.atlas build|coverage``."""
