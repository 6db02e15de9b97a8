"""Labelled states for imitation: observations, the actions to imitate, the episode of each, and the env they are for."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from training.common.observation import OBS_SIZE
from training.common.spec import EnvSpec

__all__ = ["Demonstrations"]


@dataclass
class Demonstrations:
    """Observations ``(M, 18)``, actions ``(M, 1)`` (torque / ``spec.max_torque``) and the episode of each step ``(M,)``.

    ``spec`` is the env the actions are for (a dataset's recorded spec, or the env of the rollouts); ``source``
    records where the data came from.
    """

    obs: np.ndarray
    actions: np.ndarray
    episode: np.ndarray
    source: dict = field(default_factory=dict)
    spec: EnvSpec | None = None

    def __post_init__(self) -> None:
        self.obs = np.asarray(self.obs, dtype=np.float32).reshape(-1, OBS_SIZE)
        self.actions = np.asarray(self.actions, dtype=np.float32).reshape(-1, 1)
        self.episode = np.asarray(self.episode, dtype=np.int64).reshape(-1)
        if not (len(self.obs) == len(self.actions) == len(self.episode)):
            raise ValueError(
                f"obs, actions and episode must have the same length, got {len(self.obs)}, "
                f"{len(self.actions)}, {len(self.episode)}"
            )
        if self.spec is not None and not isinstance(self.spec, EnvSpec):
            raise ValueError(f"Demonstrations.spec must be an EnvSpec or None, got {type(self.spec).__name__}")

    def __len__(self) -> int:
        return len(self.obs)

    @property
    def n_episodes(self) -> int:
        return int(len(np.unique(self.episode)))

    def concat(self, other: Demonstrations) -> Demonstrations:
        """Both sets, ``other``'s episodes renumbered after this one's (``ValueError`` if their specs differ)."""
        if self.spec is not None and other.spec is not None:
            self.spec.require_compatible(other.spec, what="these demonstrations", other_what="the added ones")
        off = int(self.episode.max()) + 1 if len(self) else 0
        return Demonstrations(
            np.concatenate([self.obs, other.obs]),
            np.concatenate([self.actions, other.actions]),
            np.concatenate([self.episode, other.episode + off]),
            {**self.source, "aggregated": self.source.get("aggregated", 0) + 1},
            self.spec if self.spec is not None else other.spec,
        )
