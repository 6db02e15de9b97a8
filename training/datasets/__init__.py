"""training.datasets: expert-demonstration datasets (Minari + ``.npz``) of both environments: writing and reading.

    python -m training.datasets generate --env RRPassiveElbow-v0 --episodes 1000 --seed 0 --out DIR

    from training.datasets import load_demonstrations, load_references, open_dataset, episode_metadata
    demos = load_demonstrations("rr/passive-elbow/expert-v1", "DIR")      # Demonstrations, with the dataset's EnvSpec
    ds = open_dataset("rr/passive-elbow/expert-v1", "DIR")                # the MinariDataset
    J_star = [m["J_star"] for m in episode_metadata(ds)]                  # without loading the episodes

Modules: :mod:`training.datasets.generate` (the procedure, files and ids), :mod:`training.datasets.episodes`
(one task: solve, replay, reasons for leaving a task out), :mod:`training.datasets.storage` (records, Minari,
``.npz``, metadata keys), :mod:`training.datasets.reader` (demonstrations, references and the recorded env spec
of a dataset, without touching ``MINARI_DATASETS_PATH``), CLI in ``python -m training.datasets``.
"""

from training.common.extras import require

require("minari", "h5py", by="training.datasets")

from training.datasets.generate import GenerateConfig, GenerateSummary, default_dataset_id, generate  # noqa: E402
from training.datasets.reader import dataset_spec, load_demonstrations, load_references, open_dataset  # noqa: E402
from training.datasets.storage import EPISODE_META_KEYS, episode_metadata, load_npz, npz_path  # noqa: E402

__all__ = [
    "GenerateConfig",
    "GenerateSummary",
    "generate",
    "default_dataset_id",
    "episode_metadata",
    "load_npz",
    "npz_path",
    "EPISODE_META_KEYS",
    "open_dataset",
    "dataset_spec",
    "load_demonstrations",
    "load_references",
]
