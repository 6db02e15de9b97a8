"""Physical parameters of the planar horizontal two-link (RR) arm.

The arm moves in a horizontal plane (no gravity, no friction).  The dynamics (eq. 2-4 of the paper) depend
on the eight physical parameters only through the three inertia constants::

    alpha = Iz1 + Iz2 + m1 r1^2 + m2 (l1^2 + r2^2)     [kg m^2]
    beta  = m2 l1 r2                                   [kg m^2]
    delta = Iz2 + m2 r2^2                              [kg m^2]

The defaults are the paper's settings (Section 7.1): unit masses, lengths and barycentric inertias with
homogeneous links (r = l/2), which give alpha = 3.5, beta = 0.5, delta = 1.25.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

__all__ = ["ArmParams"]


@dataclass(frozen=True)
class ArmParams:
    """Masses [kg], lengths [m], centre-of-mass distances [m] and barycentric inertias [kg m^2].

    Invalid values raise ``ValueError`` naming the field: masses, lengths and inertias must be positive and
    finite, and each ``r_i`` must lie in ``[0, l_i]``.
    """

    m1: float = 1.0
    """Mass of link 1 [kg]."""
    m2: float = 1.0
    """Mass of link 2 [kg]."""
    l1: float = 1.0
    """Length of link 1 [m]."""
    l2: float = 1.0
    """Length of link 2 [m] (enters only the drawing, not the dynamics)."""
    r1: float = 0.5
    """Distance from joint 1 to the centre of mass of link 1 [m]."""
    r2: float = 0.5
    """Distance from joint 2 to the centre of mass of link 2 [m]."""
    Iz1: float = 1.0
    """Barycentric inertia of link 1 about the vertical axis [kg m^2]."""
    Iz2: float = 1.0
    """Barycentric inertia of link 2 about the vertical axis [kg m^2]."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"ArmParams.{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"ArmParams.{f.name} must be finite, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        for name in ("m1", "m2", "l1", "l2", "Iz1", "Iz2"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"ArmParams.{name} must be positive, got {getattr(self, name)!r}")
        for r, l in (("r1", "l1"), ("r2", "l2")):
            if not 0.0 <= getattr(self, r) <= getattr(self, l):
                raise ValueError(
                    f"ArmParams.{r} must lie in [0, {l}] = [0, {getattr(self, l)}], got {getattr(self, r)!r}"
                )

    @property
    def alpha(self) -> float:
        """alpha = Iz1 + Iz2 + m1 r1^2 + m2 (l1^2 + r2^2) [kg m^2], eq. (4)."""
        return self.Iz1 + self.Iz2 + self.m1 * self.r1**2 + self.m2 * (self.l1**2 + self.r2**2)

    @property
    def beta(self) -> float:
        """beta = m2 l1 r2 [kg m^2], eq. (4)."""
        return self.m2 * self.l1 * self.r2

    @property
    def delta(self) -> float:
        """delta = Iz2 + m2 r2^2 [kg m^2], eq. (4)."""
        return self.Iz2 + self.m2 * self.r2**2

    def to_dict(self) -> dict[str, float]:
        """The eight fields as a plain dict (JSON-friendly)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
