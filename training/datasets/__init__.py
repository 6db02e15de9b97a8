"""training.datasets: expert-demonstration datasets (Minari + ``.npz``) of both environments.

    python -m training.datasets generate --env RRPassiveElbow-v0 --episodes 1000 --seed 0 --out DIR

    import os, minari
    os.environ["MINARI_DATASETS_PATH"] = "DIR"
    ds = minari.load_dataset("rr/passive-elbow/expert-v1")
    from training.datasets import episode_metadata
    J_star = [m["J_star"] for m in episode_metadata(ds)]       # without loading the episodes

Modules: :mod:`training.datasets.generate` (the procedure, files and ids), :mod:`training.datasets.episodes`
(one task: solve, replay, reasons for leaving a task out), :mod:`training.datasets.storage` (records, Minari,
``.npz``, metadata keys), CLI in ``python -m training.datasets``.
"""

from training._extras import require

require("minari", "h5py", by="training.datasets")

from training.datasets.generate import GenerateConfig, GenerateSummary, default_dataset_id, generate
from training.datasets.storage import EPISODE_META_KEYS, episode_metadata, load_npz, npz_path

__all__ = ["GenerateConfig", "GenerateSummary", "generate", "default_dataset_id", "episode_metadata", "load_npz",
           "npz_path", "EPISODE_META_KEYS"]
