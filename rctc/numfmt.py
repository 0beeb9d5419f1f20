"""Numbers in messages: ``[15, 15]``-style vectors (not NumPy's ``[15. 15.]``).

Messages are part of certificates and reports, so the formatting is deterministic: ``%g`` with a
fixed number of significant digits.
"""
from __future__ import annotations

import numpy as np

__all__ = ["vector"]


def vector(v, digits: int = 6) -> str:
    """``[a, b, ...]`` with ``digits`` significant digits per entry (a scalar gives ``[a]``).

    >>> vector([15.0, 15.0])
    '[15, 15]'
    >>> vector([437.98312332, 80.49294917])
    '[437.983, 80.4929]'
    """
    return "[" + ", ".join(f"{float(x):.{digits}g}" for x in np.atleast_1d(v)) + "]"
