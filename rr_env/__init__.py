"""rr_env: the planar horizontal underactuated RR arm of the paper as Gymnasium environments."""

from rr_env.params import ArmParams
from rr_env import dynamics, integrators

__all__ = ["ArmParams", "dynamics", "integrators"]
