"""Physical parameters of the planar horizontal two-link (RR) arm.

The arm moves in a horizontal plane (no gravity, no friction).  The dynamics (eq. 2-4 of the paper) depend
on the eight physical parameters only through the three inertia constants::

    alpha = Iz1 + Iz2 + m1 r1^2 + m2 (l1^2 + r2^2)     [kg m^2]
    beta  = m2 l1 r2                                   [kg m^2]
    delta = Iz2 + m2 r2^2                              [kg m^2]

The defaults are the paper's settings (Section 7.1): unit masses, lengths and barycentric inertias with
homogeneous links (r = l/2), which give alpha = 3.5, beta = 0.5, delta = 1.25.

## Limits

| quantity | allowed | why |
|----------|---------|-----|
| ``m1, m2`` [kg], ``l1, l2`` [m] | finite, in ``(0, 1e9]`` | positive by definition; the bound keeps every product finite |
| ``Iz1, Iz2`` [kg m^2] | finite, in ``[0, 1e9]`` | 0 is a point mass (or a rod about its axis) |
| ``r1, r2`` [m] | in ``[0, l_i]`` | the centre of mass lies on the link |
| ``alpha`` [kg m^2] | in ``[1e-12, 1e18]`` (:data:`ALPHA_RANGE`) | no underflow of the inertia constants or of the torques they scale |
| condition number of ``B(theta2)`` over all ``theta2`` | at most ``1e6`` (:data:`MAX_CONDITION`) | the mass matrix stays invertible to many digits.  ``det B >= Iz2 (Iz1 + m1 r1^2 + m2 l1^2) + m2 r2^2 (Iz1 + m1 r1^2)``, so ``B`` is singular (rejected) only when ``Iz2 = 0`` and either ``r2 = 0`` or link 1 has no inertia about the shoulder (``Iz1 = r1 = 0``); mass or inertia ratios beyond about 1e6 are rejected too |

Scaling every mass and inertia by a common factor (or all lengths, with the inertias as length squared) keeps
the condition number, so any arm inside these limits can be rescaled over many orders of magnitude; the
expert solves in units where ``alpha = 3.5`` (:mod:`expert.core.scaling`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from numbers import Real

__all__ = ["ArmParams", "FIELD_MAX", "ALPHA_RANGE", "MAX_CONDITION"]

FIELD_MAX = 1e9
"""Largest value of any of the eight fields (kg, m or kg m^2)."""
ALPHA_RANGE = (1e-12, 1e18)
"""Allowed range of alpha [kg m^2]."""
MAX_CONDITION = 1e6
"""Largest allowed condition number of the mass matrix B(theta2) (its maximum over theta2, at theta2 = 0)."""

_POSITIVE = ("m1", "m2", "l1", "l2")
_NON_NEGATIVE = ("Iz1", "Iz2")


@dataclass(frozen=True)
class ArmParams:
    """Masses [kg], lengths [m], centre-of-mass distances [m] and barycentric inertias [kg m^2].

    Each field takes a real number (Python or numpy scalar).  Invalid values raise ``ValueError`` naming the
    field and the allowed range (the table of limits is in the module docstring): masses and lengths in
    ``(0, 1e9]``, inertias in ``[0, 1e9]``, each ``r_i`` in ``[0, l_i]``, ``alpha`` in ``[1e-12, 1e18]`` and the
    mass matrix's condition number at most ``1e6``.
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
        values = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, Real):
                raise ValueError(f"ArmParams.{f.name} must be a real number, got {value!r}")
            v = float(value)
            if not math.isfinite(v):
                raise ValueError(f"ArmParams.{f.name} must be finite, got {value!r}")
            values[f.name] = v
        for name in _POSITIVE:
            if not 0.0 < values[name] <= FIELD_MAX:
                raise ValueError(f"ArmParams.{name} must lie in (0, {FIELD_MAX:g}], got {values[name]!r}")
        for name in _NON_NEGATIVE:
            if not 0.0 <= values[name] <= FIELD_MAX:
                raise ValueError(f"ArmParams.{name} must lie in [0, {FIELD_MAX:g}], got {values[name]!r}")
        for r, l in (("r1", "l1"), ("r2", "l2")):
            if not 0.0 <= values[r] <= values[l]:
                raise ValueError(f"ArmParams.{r} must lie in [0, {l}] = [0, {values[l]}], got {values[r]!r}")
        for name, v in values.items():
            object.__setattr__(self, name, v)
        lo, hi = ALPHA_RANGE
        if not lo <= self.alpha <= hi:
            raise ValueError(
                f"ArmParams: alpha = {self.alpha!r} kg m^2 must lie in [{lo:g}, {hi:g}] "
                f"(alpha = Iz1 + Iz2 + m1 r1^2 + m2 (l1^2 + r2^2))"
            )
        cond = self.condition_number
        if not cond <= MAX_CONDITION:
            raise ValueError(
                f"ArmParams: the mass matrix B(theta2) is (nearly) singular, condition number {cond:.3g} > "
                f"{MAX_CONDITION:g} at theta2 = 0; B is singular when Iz2 = 0 and r2 = 0, or Iz2 = 0 and "
                f"Iz1 = r1 = 0, and ill-conditioned for mass or inertia ratios beyond about 1e6"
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

    @property
    def min_det(self) -> float:
        """Smallest determinant of B(theta2) over theta2 (at cos theta2 = +-1) [kg^2 m^4], without cancellation:
        ``alpha delta - delta^2 - beta^2 = Iz2 (Iz1 + m1 r1^2 + m2 l1^2) + m2 r2^2 (Iz1 + m1 r1^2)``."""
        a1 = self.Iz1 + self.m1 * self.r1**2
        return self.Iz2 * (a1 + self.m2 * self.l1**2) + self.m2 * self.r2**2 * a1

    @property
    def condition_number(self) -> float:
        """Largest condition number of B(theta2) over theta2 (attained at theta2 = 0); ``inf`` if singular."""
        det = self.min_det
        tr = self.alpha + 2.0 * self.beta + self.delta
        if det <= 0.0:
            return math.inf
        lam_max = 0.5 * (tr + math.sqrt(max(tr * tr - 4.0 * det, 0.0)))
        return lam_max * lam_max / det

    def to_dict(self) -> dict[str, float]:
        """The eight fields as a plain dict (JSON-friendly)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_inertia_constants(cls, alpha: float, beta: float, delta: float) -> ArmParams:
        """An arm with the given inertia constants (the dynamics depend on nothing else).

        Requires ``delta > 0``, ``beta >= 0`` and ``beta^2 < delta (alpha - delta)`` (B positive definite);
        the arm built has ``m1 = m2 = 1``, ``r1 = 0`` and ``l1^2 = (beta^2 / delta + alpha - delta) / 2``.
        Used by :mod:`expert.core.scaling` for the canonical arm; ``ValueError`` outside the limits.
        """
        a, b, d = (float(v) for v in (alpha, beta, delta))
        if not (
            math.isfinite(a) and math.isfinite(b) and math.isfinite(d) and d > 0.0 and b >= 0.0 and b * b < d * (a - d)
        ):
            raise ValueError(
                f"inertia constants (alpha, beta, delta) = ({a!r}, {b!r}, {d!r}) do not describe an "
                "arm: need delta > 0, beta >= 0 and beta^2 < delta (alpha - delta)"
            )
        L2 = 0.5 * (b * b / d + a - d)
        L = math.sqrt(L2)
        r2 = b / L
        return cls(
            m1=1.0, m2=1.0, l1=L, l2=max(L, r2), r1=0.0, r2=r2, Iz1=max(a - d - L2, 0.0), Iz2=max(d - r2 * r2, 0.0)
        )
