"""Physical consistency of an uncertainty box over spatial links (masses, rotational inertias).

A link with mass ``m > 0`` and rotational inertia ``I`` about its centre of mass (the URDF
``<inertia>``, six components ``Ixx, Ixy, Ixz, Iyy, Iyz, Izz``) is physical iff

* ``I`` is positive definite, and
* the **triangle inequalities** on its principal moments hold (``I_a + I_b >= I_c``), which is
  ``Sigma = tr(I)/2 * 1 - I >= 0`` (positive semidefinite): ``Sigma`` is the second moment
  ``int r r^T dm`` of the mass distribution and ``I = tr(Sigma) 1 - Sigma``.

Over a box of parameters every component of ``I`` is an affine function of the independent
uncertain parameters (own intervals, or ties ``I_jk = f * x_source``).  The check is
**sufficient and polynomial** in the number of parameters (no vertex enumeration), in exact
rational arithmetic (every float taken at its exact binary value):

* one parameter moves the matrix (e.g. ``uncertainty.inertia``: the tensor scaled by one factor
  per link, ``I = s I0``): the family is a segment and the positive (semi)definite matrices form
  a convex cone, so the two end matrices decide it exactly;
* several parameters: with the centre matrix ``A_c`` and ``A(x) = A_c + sum_u d_u B_u``,
  ``|d_u| <= r_u``, write the perturbation ``E = D + O`` (diagonal and off-diagonal part) with
  ``|E| <= Delta = sum_u r_u |B_u|`` entrywise: ``A(x) >= A_c - diag(Delta) + O`` (Loewner
  order) and Weyl's inequality with ``||O||_2 <= rho(|O|) <= rho(Delta_off)`` give
  ``A(x) >= A_c - diag(Delta) - rho(Delta_off) 1``; ``rho(Delta_off)`` is bounded above by the
  smaller of the largest row sum and the Frobenius norm (a rational upper bound of the square
  root), and that matrix is checked by Sylvester's criterion (leading minors > 0 for
  definiteness, all principal minors >= 0 for semidefiniteness).  Exact for diagonal tensors.

A link whose mass and inertia are exactly zero (a massless frame of the chain) is accepted.

References
----------
Traversaro, Brossette, Escande, Nori, "Identification of fully physical consistent inertial
parameters using optimization on manifolds", IROS 2016 (triangle inequalities, ``Sigma >= 0``);
Weyl's eigenvalue inequality (Horn and Johnson, Matrix Analysis, Thm. 4.3.1).
"""
from __future__ import annotations

import math
import re
from fractions import Fraction
from typing import Callable, Mapping, Sequence

from rctc.errors import InputError

__all__ = ["COMPONENTS", "family_definite", "link_problems", "box_problems"]

#: the six components of a rotational inertia, in the order of the parameter names ``I{i}xx ...``
COMPONENTS = ("xx", "xy", "xz", "yy", "yz", "zz")
_POS = {"xx": (0, 0), "xy": (0, 1), "xz": (0, 2), "yy": (1, 1), "yz": (1, 2), "zz": (2, 2)}

Matrix = list  # 3x3 list of lists of Fraction


def _matrix(comp: Mapping[str, Fraction]) -> Matrix:
    a = [[Fraction(0)] * 3 for _ in range(3)]
    for c, (i, j) in _POS.items():
        a[i][j] = a[j][i] = Fraction(comp.get(c, 0))
    return a


def _det(a: Matrix) -> Fraction:
    return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))


def _definite(a: Matrix, strict: bool) -> bool:
    """Exact: ``a`` positive definite (``strict``, leading minors > 0) or semidefinite (every
    principal minor >= 0)."""
    if strict:
        return a[0][0] > 0 and a[0][0] * a[1][1] - a[0][1] ** 2 > 0 and _det(a) > 0
    d1 = all(a[i][i] >= 0 for i in range(3))
    d2 = all(a[i][i] * a[j][j] - a[i][j] ** 2 >= 0 for i, j in ((0, 1), (0, 2), (1, 2)))
    return d1 and d2 and _det(a) >= 0


def _sigma(a: Matrix) -> Matrix:
    """``tr(a)/2 * 1 - a`` (linear, so it maps each term of an affine family)."""
    h = (a[0][0] + a[1][1] + a[2][2]) / 2
    return [[(h if i == j else 0) - a[i][j] for j in range(3)] for i in range(3)]


def _sqrt_upper(x: Fraction) -> Fraction:
    """A rational ``r >= sqrt(x)`` (``x >= 0``), within a relative 1e-12 or so."""
    if x <= 0:
        return Fraction(0)
    r = Fraction(math.sqrt(float(x)) * (1 + 1e-12))
    while r * r < x:
        r *= Fraction(1000000000001, 1000000000000)
    return r


def _rho_upper(delta: Matrix) -> Fraction:
    """A rational upper bound of the spectral radius of a non-negative symmetric matrix."""
    row = max(sum(delta[i]) for i in range(3))
    frob = _sqrt_upper(sum(x * x for r in delta for x in r))
    return min(row, frob)


def family_definite(center: Matrix, terms: Sequence[tuple[Matrix, Fraction]], strict: bool) -> bool:
    """Sufficient (exact for one term): ``center + sum_u d_u B_u`` is positive definite
    (``strict``) or semidefinite for every ``|d_u| <= r_u``; ``terms`` = ``[(B_u, r_u), ...]``."""
    terms = [(b, Fraction(r)) for b, r in terms if r != 0 and any(x != 0 for row in b for x in row)]
    if not terms:
        return _definite(center, strict)
    if len(terms) == 1:
        b, r = terms[0]
        return all(_definite([[center[i][j] + s * r * b[i][j] for j in range(3)] for i in range(3)], strict)
                   for s in (-1, 1))
    delta = [[sum(r * abs(b[i][j]) for b, r in terms) for j in range(3)] for i in range(3)]
    off = [[delta[i][j] if i != j else Fraction(0) for j in range(3)] for i in range(3)]
    rb = _rho_upper(off)
    return _definite([[center[i][j] - (delta[i][i] + rb if i == j else 0) for j in range(3)]
                      for i in range(3)], strict)


def link_problems(label: str, mass: tuple[Fraction, Fraction], center: Matrix,
                  terms: Sequence[tuple[Matrix, Fraction]], field: str,
                  mass_field: str | None = None) -> list[InputError]:
    """The physical problems of one link over a box (empty when consistent).

    ``mass = (lower, upper)``; ``center`` the inertia matrix at the box centre and ``terms`` its
    affine terms (see :func:`family_definite`); ``field`` (``mass_field``) names the config entry
    an inertia (mass) error is attached to; ``label`` names the link (``link 3 (panda_link3)``).
    """
    lo, hi = mass
    moving = any(r != 0 for _b, r in terms)
    if lo == 0 and hi == 0 and not moving and all(x == 0 for row in center for x in row):
        return []                                           # a massless frame
    out = []
    if not lo > 0:
        out.append(InputError(mass_field or field, f"{label}: a positive mass on the whole box",
                              [float(lo), float(hi)]))
    if not family_definite(center, terms, strict=True):
        out.append(InputError(field, f"{label}: a positive definite rotational inertia on the whole box",
                              _shown(center, terms), hint="narrow the inertia range or use "
                              "uncertainty.inertia (the tensor scaled by one factor, shape kept)"))
    elif not family_definite(_sigma(center), [(_sigma(b), r) for b, r in terms], strict=False):
        out.append(InputError(field, f"{label}: principal moments satisfying the triangle inequalities "
                              "I_a + I_b >= I_c on the whole box", _shown(center, terms),
                              hint="a rotational inertia violating them is no mass distribution; "
                                   "narrow the inertia range or use uncertainty.inertia (the tensor "
                                   "scaled by one factor, shape kept)"))
    return out


def _shown(center: Matrix, terms) -> dict:
    c = {k: float(center[i][j]) for k, (i, j) in _POS.items()}
    rad = {k: float(sum(r * abs(b[i][j]) for b, r in terms)) for k, (i, j) in _POS.items()}
    return {"I_center": c, "half_width": rad}


_INAME = re.compile(r"I(\d+)(xx|xy|xz|yy|yz|zz)$")
_MNAME = re.compile(r"m(\d+)$")


def box_problems(names: Sequence[str], nominal: Sequence[float], uncertain_names: Sequence[str],
                 lo: Sequence[float], hi: Sequence[float], ties: Mapping | None = None,
                 link_label: Callable[[int], str] | None = None,
                 field_of: Callable[[str], str] | None = None) -> list[InputError]:
    """Every physically inconsistent link of a parameter box over spatial links.

    Links are the indices ``i`` with parameters ``m{i}`` and ``I{i}xx .. I{i}zz``;
    ``ties`` maps ``name -> (source, factor)`` (``theta[name] = factor * theta[source]``).
    ``link_label(i)`` words a link (default ``link i``); ``field_of(name)`` the config field of a
    parameter's interval (default ``uncertainty``); the error of a link is attached to the field
    of the uncertain parameter that moves it most (half-width times its coefficients).
    """
    ties = dict(ties or {})
    nom = {nm: Fraction(float(v)) for nm, v in zip(names, nominal, strict=True)}
    unc = {u: (Fraction(float(a)), Fraction(float(b)))
           for u, a, b in zip(uncertain_names, lo, hi, strict=True)}
    link_label = link_label or (lambda i: f"link {i}")
    field_of = field_of or (lambda name: "uncertainty")

    def affine(name: str) -> tuple[Fraction, dict]:
        """``name`` = const + sum coeff_u * (x_u - centre_u): (value at the centre, {u: coeff})."""
        if name in unc:
            a, b = unc[name]
            return (a + b) / 2, {name: Fraction(1)}
        if name in ties:
            src, fac = ties[name]
            c, co = affine(src)
            f = Fraction(float(fac))
            return f * c, {u: f * k for u, k in co.items()}
        return nom[name], {}

    links = sorted({int(m.group(1)) for nm in names for m in [_INAME.match(nm)] if m})
    out = []
    for i in links:
        comps = [f"I{i}{c}" for c in COMPONENTS]
        if any(c not in nom for c in comps) or f"m{i}" not in nom:
            continue
        centre, coeffs = {}, {}
        for c, nm in zip(COMPONENTS, comps, strict=True):
            centre[c], co = affine(nm)
            for u, k in co.items():
                coeffs.setdefault(u, {})[c] = k
        terms = [(_matrix(co), (unc[u][1] - unc[u][0]) / 2) for u, co in coeffs.items()]
        mc, mco = affine(f"m{i}")
        mr = sum(abs(k) * (unc[u][1] - unc[u][0]) / 2 for u, k in mco.items())
        weight = {u: (unc[u][1] - unc[u][0]) * sum(abs(k) for k in co.values()) for u, co in coeffs.items()}
        movers = sorted((u for u in coeffs if weight[u] > 0), key=lambda u: -weight[u])   # largest first
        mmovers = [u for u in mco if unc[u][1] != unc[u][0]]
        field = field_of(movers[0]) if movers else "model.parameters"
        mfield = field_of(mmovers[0]) if mmovers else "model.parameters"
        out += link_problems(link_label(i), (mc - mr, mc + mr), _matrix(centre), terms, field, mfield)
    return out
