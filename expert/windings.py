"""Deprecated alias of :mod:`expert.variants.windings` (the windings of modulo target angles), kept for one release.

The names are those of :mod:`expert.variants.windings` (:func:`search` takes the literal solve, as it did).
"""

from expert.variants.windings import (BOUND_MARGIN, CENTER_SHRINK, WINDING_STARTS, Plan, literal, lower_bound, nearest,
                                      plan, relevant, search)

__all__ = ["WINDING_STARTS", "BOUND_MARGIN", "CENTER_SHRINK", "Plan", "relevant", "literal", "nearest", "lower_bound",
           "plan", "search"]
