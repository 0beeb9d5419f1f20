"""Soundness fuzz (issue 10): rctc's rigorous bounds on sup|rho_i| against Pinocchio.

For seeded random configs (2- and 3-link chains; random masses, lengths, COMs, inertias,
friction; a random subset of uncertain parameters with relative or asymmetric absolute ranges,
off-centre Coulomb ranges and degenerate ranges away from the nominal value; random sums of
sines as trajectories, periodic on their ``t_range`` or declared non-periodic; random gains,
disturbance bounds and initial error sets, sometimes zero) we run
``rctc.bound.bound_mismatch`` and then evaluate the complete mismatch ``rho`` with Pinocchio
(``tests/_pin_reference.py``: no rctc evaluator involved) at >= 1000 points of
box x time x tube -- box vertices (all of them when few, random sign patterns otherwise), tube
corners, interior points, mixed face points, points around the witnesses and a short hill climb
from the worst points -- with ``sigma = sgn(dq)`` and the worst-case ``tau_d = +-d_i``.
Asserted for every config (the reference values are Pinocchio's):

* ``|rho_i| <= U_i (1 + 1e-9) + 1e-9`` at every point, ``||rho||_2 <= U_2norm (1 + 1e-9) + 1e-9``;
* each witness lies in the domain (box, t_range, tube, ``sigma in sgn(dq)``, ``|tau_d| <= d``)
  and re-evaluates in Pinocchio to the reported lower bound within 1e-6 (relative);
* the eigenvalues of Pinocchio's ``M`` at every point lie in the tube's ``[mu_min, mu_max]``, and
  the tube is at least the one the invariance argument (rctc.bound.engine docstring) gives from them;
* every reported number is finite; ``certified`` only if ``k_i >= U_i``; a ``NumericalError``
  from rctc is a failure (the generator produces no degenerate configs).

The fast subset (``FAST_SEEDS``, 16 configs) runs by default; the rest (``SLOW_SEEDS``, 84 more:
100 configs in all) is marked ``slow`` (CI runs it).  On the pre-fix code (issue 10 item 1: an int
gradient treated
as a structural zero in ``rctc/bound/engine.py``) the "stress" configs -- non-zero initial error, light
distal link, uncertain viscous coefficient, off-centre Coulomb range -- fail here.
"""
from __future__ import annotations

import inspect
import itertools
import math
import time

import numpy as np
import pytest
import sympy
from _configs import FALSE_CERT_D1
from _pin_reference import (
    Desired,
    PinChain,
    RhoReference,
    SineSum,
    christoffel_from_crba,
    nominal_from_config,
    parameter_names,
    two_link_point_mass,
)

import rctc.bound.engine as rb
from rctc.errors import NumericalError
from rctc.expr import T, parse_expression
from rctc.problem.config import config_from_dict

pytest.importorskip("pinocchio")

FAST_SEEDS = list(range(16))           # 4 families of 4
SLOW_SEEDS = list(range(1000, 1084))   # 21 families of 4: with the fast ones, 100 configs
REL_GAP = 0.05
# box evaluations per objective, by number of links: enough for the bounds to be tight on most
# 2-link configs (the unsound bound of issue 10 item 1 only shows once the search has refined the
# tube dimensions; see test_fuzz_catches_the_int_gradient_bug), cheap for n = 3 (generation and the
# inertia proof dominate there)
WORK_BUDGET = {2: 1500, 3: 300}
TIME_BUDGET = 0.5             # seconds (only for the pre-issue-10 signature with time_budget)
N_POINTS = 1000               # structured + random points per config (hill climb and witnesses extra)
TOL_REL, TOL_ABS = 1e-9, 1e-9
WITNESS_REL = 1e-6


# ----------------------------------------------------------------------------------------------
# Random configs
# ----------------------------------------------------------------------------------------------
def _r(x, digits=6):
    """Round to a few significant digits (so the config strings are short and exact)."""
    return float(f"{x:.{digits}g}")


FAMILY = 4   # consecutive seeds share a structure (n, trajectory, uncertain names, zero pattern)


def _family(f: int) -> dict:
    """The structure of family ``f``: rctc generates its enclosure code once per structure
    (SymPy, seconds for n = 3), so members of a family differ only in their numbers."""
    rng = np.random.default_rng(1_000_003 * (f + 1))
    n = 3 if f % 4 == 3 else 2
    stress = bool(f % 4 in (0, 2) or rng.random() < 0.3)   # the class of issue 10 item 1
    tie_com = bool(rng.random() < 0.7)
    zero = {"I": [bool(rng.random() < 0.4) for _ in range(n)],
            "v": [bool(rng.random() < 0.15) for _ in range(n)],
            "p": [bool(rng.random() < 0.15) for _ in range(n)]}
    if stress:   # light distal link with its COM near the joint, friction, no rotational inertia
        zero["v"][-1] = zero["p"][-1] = False
        zero["I"][-1] = True
    cand = [f"{k}{i}" for k in ("m", "l", "v", "p") for i in range(1, n + 1)]
    cand += [f"I{i}" for i in range(1, n + 1) if not zero["I"][i - 1]]
    if not tie_com:
        cand += [f"lc{i}" for i in range(1, n + 1)]
    if rng.random() < 0.15:
        cand.append("g")
    k_unc = int(rng.integers(0, min(len(cand), 6) + 1))
    chosen = [str(c) for c in rng.choice(cand, size=k_unc, replace=False)]
    if stress:
        for nm in (f"v{n}", f"p{n}"):
            if nm not in chosen:
                chosen.append(nm)
    # trajectory: sums of sines; period and start as dyadic ratios (exact as floats in t_range
    # and in the config strings, so periodicity is provable symbolically)
    periodic = bool(rng.random() < 0.75)
    Td = int(rng.choice([1, 2, 4]))
    Tn = int(rng.integers(max(1, Td // 2), 3 * Td + 1))
    t0n, t0d = (0, 1) if rng.random() < 0.6 else (int(rng.integers(-4, 5)), 4)
    joints = []
    for _ in range(n):
        K = int(rng.integers(1, 4))
        terms = []
        for _k in range(K):
            a = _r(rng.uniform(0.05, 1.0) / K, 4)
            phi = _r(rng.uniform(-math.pi, math.pi), 4)
            mw = int(rng.integers(1, 4)) if periodic else _r(rng.uniform(0.5, 12.0), 4)
            terms.append((a, mw, phi))
        joints.append(SineSum(_r(rng.uniform(-1.0, 1.0), 4), tuple(terms), (t0n, t0d),
                              (Tn, Td) if periodic else None))
    gravity = 9.81 if rng.random() < 0.7 else _r(rng.uniform(0.5, 12.0))
    return {"n": n, "stress": stress, "tie_com": tie_com, "zero": zero, "chosen": chosen,
            "joints": joints, "periodic": periodic, "t_range": [t0n / t0d, t0n / t0d + Tn / Td],
            "gravity": gravity}


def random_config(seed: int):
    """A random raw config dict and its desired trajectory (closed-form derivatives)."""
    fam = _family(seed // FAMILY)
    rng = np.random.default_rng(seed)
    n, stress, zero = fam["n"], fam["stress"], fam["zero"]
    links = []
    for i in range(n):
        length = _r(rng.uniform(0.3, 1.2))
        mass = _r(rng.uniform(0.2, 2.0) if (stress and i == n - 1) else rng.uniform(0.5, 15.0))
        if stress and i == n - 1:    # small M_nn: large sqrt(mu_max/mu_min), a wide (e, de) tube
            com = _r(length * rng.uniform(0.05, 0.25))
        else:
            com = _r(length * rng.uniform(0.1, 1.0)) if rng.random() < 0.7 else length
        inertia = 0.0 if zero["I"][i] else _r(rng.uniform(0.01, 2.0) * mass * length ** 2 / 12)
        links.append({"mass": mass, "length": length, "com": com, "inertia": inertia,
                      "viscous": 0.0 if zero["v"][i] else _r(rng.uniform(0.05, 10.0)),
                      "coulomb": 0.0 if zero["p"][i] else _r(rng.uniform(0.05, 8.0))})
    cfg = {"name": f"fuzz-{seed}", "model": {"gravity": fam["gravity"], "links": links}}
    nom = nominal_from_config(cfg)

    # uncertainty: relative / asymmetric absolute / off-centre Coulomb / degenerate off-nominal
    relative, absolute = {}, {}
    for nm in fam["chosen"]:
        v0 = nom[nm]
        kind = nm.rstrip("0123456789")
        positive = kind in ("m", "l", "g")
        u = rng.random()
        if nm.startswith("p") and (stress or u < 0.3):      # off-centre Coulomb range
            a = v0 * rng.uniform(0.05, 0.4) + rng.uniform(0.0, 0.5)
            lo, hi = (v0, v0 + a) if rng.random() < 0.5 else (max(0.0, v0 - 0.2 * a), v0 + a)
            absolute[nm] = [_r(lo), _r(hi)]
        elif u < 0.4 and v0 > 0:
            relative[nm] = _r(rng.uniform(0.01, 0.3))
        elif u < 0.9:
            lo = v0 * (1 - rng.uniform(0.0, 0.3))
            hi = v0 * (1 + rng.uniform(0.0, 0.3)) + (0.0 if positive or v0 > 0 else rng.uniform(0, 1))
            if positive:
                lo = max(lo, 0.05 * v0)
            absolute[nm] = [_r(lo), _r(max(hi, lo))]
        else:                                             # degenerate, away from the nominal value
            c = v0 * rng.uniform(0.8, 1.3) + (0.0 if positive or v0 > 0 else rng.uniform(0, 1))
            absolute[nm] = [_r(c), _r(c)]
    cfg["uncertainty"] = {"tie_com": fam["tie_com"], "params": list(fam["chosen"]),
                          "default_relative": 0.0, "relative": relative, "absolute": absolute}
    joints = fam["joints"]
    desired = Desired(joints)
    cfg["trajectory"] = {"q_d": [j.text() for j in joints], "t_range": list(fam["t_range"]),
                         "periodic": fam["periodic"]}

    d = [_r(rng.uniform(0.0, 5.0)) if rng.random() < 0.8 else 0.0 for _ in range(n)]
    cfg["disturbance"] = {"bound": d if rng.random() < 0.6 else d[0]}
    # non-zero initial sets (for n = 3 the inertia proof behind the tube costs 10-20 s: only the
    # first member of every fourth 3-link family -- seeds 12 and 1036)
    nonzero = ((stress or rng.random() < 0.5) if n == 2
               else (seed % FAMILY == 0 and (seed // FAMILY) % 16 == 3))
    if nonzero:
        e0 = [_r(rng.uniform(0.0, 0.04), 4) for _ in range(n)]
        de0 = [_r(rng.uniform(0.0, 0.08), 4) for _ in range(n)]
    else:
        e0, de0 = [0.0] * n, [0.0] * n
    cfg["initial_error"] = {"e": e0, "de": de0}
    kv = _r(rng.uniform(2.0, 40.0), 5)
    kp = _r(kv * (rng.uniform(1.0, 3.0) if stress else rng.uniform(0.5, 5.0)), 5)
    kk = [_r(rng.uniform(1.0, 300.0), 5) for _ in range(n)]
    cfg["gains"] = {"kp": kp, "kv": kv, "k": kk if rng.random() < 0.6 else kk[0]}
    cfg["simulation"] = {"enabled": False}
    return cfg, desired


def _domain(cfg):
    """Uncertain names and their intervals, as written in the config (relative -> absolute)."""
    nom = nominal_from_config(cfg)
    unc = cfg["uncertainty"]
    out = {}
    for nm in unc["params"]:
        if nm in unc["absolute"]:
            out[nm] = tuple(float(x) for x in unc["absolute"][nm])
        else:
            r = float(unc["relative"].get(nm, unc["default_relative"]))
            out[nm] = (nom[nm] * (1 - r), nom[nm] * (1 + r))
    return out


def _per_joint(x, n):
    return [float(v) for v in x] if isinstance(x, list) else [float(x)] * n


# ----------------------------------------------------------------------------------------------
# The bound under test
# ----------------------------------------------------------------------------------------------
_PARAMS = inspect.signature(rb.bound_mismatch).parameters
_STATUSES = ("certified", "not_certified", "inconclusive") if "work_budget" in _PARAMS \
    else ("certified", "not_certified")   # before issue 10 there was no "inconclusive"


def run_bound(problem, **override):
    kw = {"rel_gap": REL_GAP}
    if "work_budget" in _PARAMS:
        kw["work_budget"] = WORK_BUDGET[problem.n]
    elif "time_budget" in _PARAMS:
        kw["time_budget"] = TIME_BUDGET
    kw.update(override)
    return rb.bound_mismatch(problem, **kw)


# ----------------------------------------------------------------------------------------------
# The check of one config
# ----------------------------------------------------------------------------------------------
class _Checker:
    def __init__(self, cfg, desired, res, seed):
        self.cfg, self.res = cfg, res
        self.n = n = len(cfg["model"]["links"])
        self.ref = RhoReference(cfg, desired)
        self.dom = _domain(cfg)
        self.names = list(self.dom)
        self.lo = np.array([self.dom[k][0] for k in self.names])
        self.hi = np.array([self.dom[k][1] for k in self.names])
        self.t0, self.t1 = (float(x) for x in cfg["trajectory"]["t_range"])
        self.E = np.asarray(res.tube.e_max, dtype=float)
        self.dE = np.asarray(res.tube.de_max, dtype=float)
        self.d = np.array(_per_joint(cfg["disturbance"]["bound"], n))
        self.U = np.array([j.upper for j in res.per_joint], dtype=float)
        self.U2 = float(res.two_norm.upper)
        self.rng = np.random.default_rng(seed + 7_000_003)
        self.points = 0
        self.violations = []
        self.eig = [math.inf, -math.inf]
        self.worst_ratio = np.zeros(n)

    # one point: x (uncertain values), t, e, de -> per-joint worst-case |rho_i| (+ bookkeeping)
    def value(self, x, t, e, de):
        th = self.ref.full_theta(dict(zip(self.names, x, strict=True)))
        rho0, sigma, M = self.ref.rho(th, t, e, de, rng=self.rng)
        tau = np.where(rho0 >= 0, 1.0, -1.0) * self.d
        absr = np.abs(rho0 + tau)
        self.points += 1
        lam = np.linalg.eigvalsh(M)
        self.eig[0] = min(self.eig[0], float(lam[0]))
        self.eig[1] = max(self.eig[1], float(lam[-1]))
        lim = self.U * (1 + TOL_REL) + TOL_ABS
        bad = absr > lim
        if np.any(bad) or float(np.linalg.norm(absr)) > self.U2 * (1 + TOL_REL) + TOL_ABS:
            theta_unc = dict(zip(self.names, map(float, x), strict=True))
            self.violations.append({"theta_unc": theta_unc, "t": float(t),
                                    "e": list(map(float, e)), "de": list(map(float, de)),
                                    "sigma": sigma.tolist(), "tau_d": tau.tolist(),
                                    "abs_rho": absr.tolist(), "U": self.U.tolist(),
                                    "two_norm": float(np.linalg.norm(absr)), "U2": self.U2})
        ratio = absr / np.maximum(self.U, 1e-300)
        self.worst_ratio = np.maximum(self.worst_ratio, ratio)
        return ratio

    def _vertex_x(self, k):
        nu = len(self.names)
        if nu == 0:
            return [np.zeros(0)] * k
        if 2 ** nu <= k:
            verts = [np.where(np.array(s) > 0, self.hi, self.lo)
                     for s in itertools.product((-1, 1), repeat=nu)]
            return [verts[i % len(verts)] for i in range(k)]
        return [np.where(self.rng.random(nu) < 0.5, self.lo, self.hi) for _ in range(k)]

    def _corner(self, w):
        return np.where(self.rng.random(self.n) < 0.5, -w, w)

    def sample(self, n_points):
        rng = self.rng
        nA = n_points * 2 // 5
        nB = n_points * 3 // 10
        nC = n_points - nA - nB
        pts = []
        # A: box vertices x tube corners x random t (and the ends of t_range)
        for j, x in enumerate(self._vertex_x(nA)):
            t = self.t0 if j % 20 == 0 else self.t1 if j % 20 == 1 else rng.uniform(self.t0, self.t1)
            pts.append((x, t, self._corner(self.E), self._corner(self.dE)))
        # B: uniform interior
        for _ in range(nB):
            pts.append((rng.uniform(self.lo, self.hi), rng.uniform(self.t0, self.t1),
                        rng.uniform(-self.E, self.E), rng.uniform(-self.dE, self.dE)))
        # C: mixed -- each coordinate on a face with probability 1/2, else interior
        for _ in range(nC):
            def mix(lo, hi):
                u = rng.uniform(lo, hi)
                f = np.where(rng.random(lo.shape) < 0.5, lo, hi)
                return np.where(rng.random(lo.shape) < 0.5, f, u)
            pts.append((mix(self.lo, self.hi), rng.uniform(self.t0, self.t1),
                        mix(-self.E, self.E), mix(-self.dE, self.dE)))
        scored = []
        for p in pts:
            r = self.value(*p)
            scored.append((r, p))
        return scored

    def _clip(self, x, t, e, de):
        return (np.clip(x, self.lo, self.hi), float(np.clip(t, self.t0, self.t1)),
                np.clip(e, -self.E, self.E), np.clip(de, -self.dE, self.dE))

    def climb(self, start, joint, steps=40):
        """Random local search maximising |rho_joint|/U_joint from ``start``."""
        rng = self.rng
        best = start
        best_r = self.value(*best)[joint]
        scale = 0.2
        wx = self.hi - self.lo
        wt = self.t1 - self.t0
        for _ in range(steps):
            x, t, e, de = best
            cand = self._clip(x + scale * wx * rng.normal(size=x.shape), t + scale * wt * rng.normal(),
                              e + scale * self.E * rng.normal(size=self.n),
                              de + scale * self.dE * rng.normal(size=self.n))
            r = self.value(*cand)[joint]
            if r > best_r:
                best, best_r = cand, r
            else:
                scale = max(scale * 0.85, 1e-4)
        return best_r

    def witness_points(self, k=20):
        """Points around the witnesses of the per-joint bounds."""
        for jb in self.res.per_joint:
            w = jb.witness
            x = np.array([w["theta"][nm] for nm in self.names], dtype=float)
            for _ in range(k):
                s = 10.0 ** self.rng.uniform(-6, -1)
                self.value(*self._clip(x + s * (self.hi - self.lo) * self.rng.normal(size=x.shape),
                                       w["t"] + s * (self.t1 - self.t0) * self.rng.normal(),
                                       np.asarray(w["e"]) + s * self.E * self.rng.normal(size=self.n),
                                       np.asarray(w["de"]) + s * self.dE * self.rng.normal(size=self.n)))

    def check_witnesses(self):
        """Each witness is in the domain and re-evaluates (Pinocchio) to the reported lower bound."""
        problems = []
        res, n = self.res, self.n
        full_nom = self.ref.nominal
        objs = [(f"joint{i + 1}", jb, i) for i, jb in enumerate(res.per_joint)]
        objs.append(("two_norm", res.two_norm, None))
        for name, jb, i in objs:
            w = jb.witness
            if w is None:
                problems.append(f"{name}: no witness")
                continue
            th = {k: float(v) for k, v in w["theta"].items()}
            x = {nm: th[nm] for nm in self.names}
            for nm, (lo, hi) in self.dom.items():
                tol = 1e-12 * max(1.0, abs(lo), abs(hi))
                if not lo - tol <= th[nm] <= hi + tol:
                    problems.append(f"{name}: witness {nm} = {th[nm]!r} outside [{lo!r}, {hi!r}]")
            expect = self.ref.full_theta(x)
            for nm in parameter_names(n):
                if abs(expect[nm] - th[nm]) > 1e-12 * max(1.0, abs(full_nom[nm])):
                    problems.append(f"{name}: witness {nm} = {th[nm]!r}, expected {expect[nm]!r}")
            t = float(w["t"])
            e, de = np.asarray(w["e"], float), np.asarray(w["de"], float)
            sigma, tau = np.asarray(w["sigma"], float), np.asarray(w["tau_d"], float)
            if e.shape != (n,) or de.shape != (n,) or sigma.shape != (n,) or tau.shape != (n,):
                problems.append(f"{name}: witness arrays of the wrong shape")
                continue
            if not self.t0 - 1e-12 <= t <= self.t1 + 1e-12:
                problems.append(f"{name}: witness t = {t!r} outside t_range")
            if np.any(np.abs(e) > self.E * (1 + 1e-12)) or np.any(np.abs(de) > self.dE * (1 + 1e-12)):
                problems.append(f"{name}: witness (e, de) outside the tube")
            if np.any(np.abs(tau) > self.d * (1 + 1e-12)):
                problems.append(f"{name}: witness |tau_d| > d")
            _qd, dqd, _ = self.ref.desired(np.array([t]))
            dq = dqd[0] + de
            for j in range(n):
                ok = abs(sigma[j]) <= 1 if dq[j] == 0 else sigma[j] == np.sign(dq[j])
                if not ok:
                    problems.append(f"{name}: witness sigma_{j + 1} = {sigma[j]} not in sgn(dq) "
                                    f"(dq = {dq[j]!r})")
            rho, _, _ = self.ref.rho(expect, t, e, de, sigma=sigma, tau_d=tau)
            val = float(abs(rho[i])) if i is not None else float(np.linalg.norm(rho))
            if not abs(val - jb.lower) <= WITNESS_REL * max(abs(jb.lower), 1e-9):
                problems.append(f"{name}: witness re-evaluates to {val!r} in Pinocchio, "
                                f"reported lower {jb.lower!r}")
            if val > jb.upper * (1 + TOL_REL) + TOL_ABS:
                problems.append(f"{name}: witness value {val!r} above the upper bound {jb.upper!r}")
        return problems

    def check_tube(self):
        """Sampled eigenvalues of M inside [mu_min, mu_max]; the tube at least the invariance one."""
        problems = []
        tube, n = self.res.tube, self.n
        gam = self.ref.gamma
        e0 = np.array(_per_joint(self.cfg["initial_error"]["e"], n))
        de0 = np.array(_per_joint(self.cfg["initial_error"]["de"], n))
        if not (np.allclose(tube.e0, e0, rtol=0, atol=0) and np.allclose(tube.de0, de0, rtol=0, atol=0)):
            problems.append(f"tube initial set {tube.e0}, {tube.de0} != config {e0}, {de0}")
        if tube.mu_min is not None:
            mu_min, mu_max = float(tube.mu_min), float(tube.mu_max)
            if not (math.isfinite(mu_min) and math.isfinite(mu_max) and 0 < mu_min <= mu_max):
                problems.append(f"tube mu bounds not finite positive: {mu_min}, {mu_max}")
                return problems
            if self.eig[0] < mu_min * (1 - 1e-9) or self.eig[1] > mu_max * (1 + 1e-9):
                problems.append(f"eig M (Pinocchio) in [{self.eig[0]!r}, {self.eig[1]!r}] not within "
                                f"the tube's [mu_min, mu_max] = [{mu_min!r}, {mu_max!r}]")
            S0 = float(np.linalg.norm(gam * e0 + de0))
            s = math.sqrt(mu_max / mu_min) * S0
            Emin = np.maximum(e0, s / gam)
            dEmin = s + gam * Emin
            if np.any(self.E < Emin * (1 - 1e-12)) or np.any(self.dE < dEmin * (1 - 1e-12)):
                problems.append(f"tube (E, dE) = ({self.E}, {self.dE}) smaller than the invariance "
                                f"tube ({Emin}, {dEmin}) from mu = [{mu_min}, {mu_max}]")
        elif (np.any(e0 > 0) or np.any(de0 > 0)) and (self.res.status == "certified" or tube.invariant):
            # no inertia bounds for a non-zero initial set: the tube cannot be invariant
            problems.append("non-zero initial set, no inertia bounds, yet certified/invariant")
        return problems


def check_config(seed: int, *, n_points: int = N_POINTS) -> dict:
    cfg, desired = random_config(seed)
    return check_bound(cfg, desired, seed, n_points=n_points)


def check_bound(cfg: dict, desired: Desired, seed: int, *, n_points: int = N_POINTS, **bound_kw) -> dict:
    """Run rctc's bound on ``cfg`` and check it against Pinocchio (see the module docstring)."""
    problem = config_from_dict(cfg).problem
    t_start = time.perf_counter()
    try:
        res = run_bound(problem, **bound_kw)
    except NumericalError as err:
        pytest.fail(f"seed {seed}: rctc raised NumericalError: {err}\nconfig: {cfg!r}")
    t_bound = time.perf_counter() - t_start
    n = len(cfg["model"]["links"])
    nums = [j.upper for j in res.per_joint] + [j.lower for j in res.per_joint] + \
        [res.two_norm.upper, res.two_norm.lower, res.inf_norm.upper]
    assert all(math.isfinite(v) for v in nums), (seed, nums)
    assert res.status in ("certified", "not_certified", "inconclusive"), res.status
    k = np.array(_per_joint(cfg["gains"]["k"], n))
    U = np.array([j.upper for j in res.per_joint])
    L = np.array([j.lower for j in res.per_joint])
    assert np.all(L <= U * (1 + 1e-9)), (seed, L, U)
    if res.status == "certified":
        assert np.all(k >= U), (seed, k, U)
        assert res.tube.invariant
    if res.status == "inconclusive":   # issue 10: L_i <= k_i < U_i for some joint, none proven to fail
        assert np.all(k >= L) and np.any(k < U), (seed, k, L, U)
    if res.status == "not_certified" and "inconclusive" in _STATUSES:
        # a proof of failure: a witness above k (re-evaluated in Pinocchio below), or a tube that
        # could not be closed (no inertia bounds for a non-zero initial set)
        tube_failed = res.tube.mu_min is None and res.tube.S0 > 0
        assert np.any(L > k) or tube_failed, (seed, k, L, U, res.message)

    chk = _Checker(cfg, desired, res, seed)
    t1 = time.perf_counter()
    scored = chk.sample(n_points)
    chk.witness_points()
    for j in range(n):   # hill climb from the 2 worst points of each joint
        for r, p in sorted(scored, key=lambda rp: -rp[0][j])[:2]:
            chk.climb(p, j)
    problems = chk.check_witnesses() + chk.check_tube()
    t_ref = time.perf_counter() - t1
    if chk.violations:
        v = max(chk.violations, key=lambda v: max(a / u for a, u in zip(v["abs_rho"], v["U"], strict=True)))
        problems.append(f"{len(chk.violations)} of {chk.points} Pinocchio points exceed the rigorous "
                        f"bound; worst: {v!r}")
    if problems:
        pytest.fail(f"seed {seed}: " + "\n".join(problems) + f"\nconfig: {cfg!r}")
    return {"seed": seed, "n": n, "points": chk.points, "status": res.status, "result": res, "checker": chk,
            "worst_ratio": chk.worst_ratio.tolist(), "bound_s": t_bound, "ref_s": t_ref}


# ----------------------------------------------------------------------------------------------
# The reference itself, validated against closed forms
# ----------------------------------------------------------------------------------------------
def test_reference_matches_closed_form_two_link_point_masses():
    # DESIGN.md / paper eq. (37) (corrected C): point masses at the link ends, lc = l, I = 0
    rng = np.random.default_rng(11)
    chain = PinChain(2)
    worst = 0.0
    for _ in range(50):
        m1, m2 = rng.uniform(0.5, 12, 2)
        l1, l2 = rng.uniform(0.3, 1.5, 2)
        g = rng.uniform(0, 12)
        chain.set_params({"m1": m1, "m2": m2, "l1": l1, "l2": l2, "lc1": l1, "lc2": l2,
                          "I1": 0.0, "I2": 0.0, "g": g})
        q, dq = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-4, 4, 2)
        M, C, G = chain.MCG(q, dq)
        Mr, Cr, Gr = two_link_point_mass(m1, m2, l1, l2, g, q, dq)
        worst = max(worst, np.abs(M - Mr).max(), np.abs(C - Cr).max(), np.abs(G - Gr).max())
    assert worst < 1e-10, worst


def test_reference_in_place_update_equals_fresh_model_and_christoffel():
    # in-place parameter updates == a model built from scratch (derivations/pinocchio_reference.py);
    # Pinocchio's C is the Christoffel matrix of its own M (central differences of crba)
    from derivations.pinocchio_reference import build_pinocchio_model, pinocchio_dynamics
    rng = np.random.default_rng(12)
    for n in (2, 3):
        chain = PinChain(n)
        names = parameter_names(n)
        for _ in range(5):
            th = {nm: float(rng.uniform(0.2, 2.0)) for nm in names}
            chain.set_params(th)
            model, data = build_pinocchio_model(n, np.array([th[nm] for nm in names]))
            q, dq = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
            M, C, G = chain.MCG(q, dq)
            ref = pinocchio_dynamics(model, data, q, dq)
            np.testing.assert_allclose(M, ref["M"], atol=1e-12)
            np.testing.assert_allclose(C, ref["C"], atol=1e-12)
            np.testing.assert_allclose(G, ref["G"], atol=1e-12)
            np.testing.assert_allclose(C, christoffel_from_crba(chain, q, dq), atol=1e-6)


def test_reference_rho_closed_form_and_trajectory_derivatives():
    # rho at a point vs the closed form of the 2-link point-mass arm, term by term (DESIGN.md);
    # the trajectory derivatives vs central differences of q_d
    cfg = {"model": {"gravity": 9.81, "links": [
        {"mass": 10.0, "length": 1.1, "com": 1.1, "inertia": 0.0, "viscous": 10.0, "coulomb": 30.0},
        {"mass": 2.0, "length": 0.8, "com": 0.8, "inertia": 0.0, "viscous": 10.0, "coulomb": 30.0}]},
        "uncertainty": {"tie_com": True}, "gains": {"kp": 5.0, "kv": 3.0}}
    des = Desired([SineSum(0.1, ((0.7, 1, 0.3), (0.2, 3, -1.0)), (0, 1), (1, 1)),
                   SineSum(-0.2, ((0.5, 2.5, 0.1),), (1, 2), None)])
    ref = RhoReference(cfg, des)
    th = ref.full_theta({"m2": 2.4, "l2": 0.9, "v1": 11.0, "p2": 33.0})
    assert th["lc2"] == pytest.approx(0.9)   # tie_com: lc2 moves with l2
    t, e, de = 0.37, np.array([0.05, -0.02]), np.array([0.3, 0.1])
    sigma, tau = np.array([1.0, -1.0]), np.array([0.4, -0.7])
    rho, _, _ = ref.rho(th, t, e, de, sigma=sigma, tau_d=tau)
    qd, dqd, ddqd = (a[0] for a in des(np.array([t])))
    h = 1e-5
    qp, qm = des(np.array([t + h]))[0][0], des(np.array([t - h]))[0][0]
    np.testing.assert_allclose((qp - qm) / (2 * h), dqd, rtol=0, atol=1e-6)  # O(h^2 q_d''')
    np.testing.assert_allclose((qp - 2 * qd + qm) / h ** 2, ddqd, rtol=0, atol=1e-3)
    gam = 5.0 / 3.0
    q, dq = qd + e, dqd + de
    M, C, G = two_link_point_mass(10.0, 2.4, 1.1, 0.9, 9.81, q, dq)
    M0, C0, G0 = two_link_point_mass(10.0, 2.0, 1.1, 0.8, 9.81, q, dq)
    want = (M @ (ddqd - gam * de) + C @ (dqd - gam * e) + G + np.array([11.0, 10.0]) * dq
            + np.array([30.0, 33.0]) * sigma + tau
            - (M0 @ ddqd + C0 @ dq + G0 + 10.0 * dq + 30.0 * sigma))
    np.testing.assert_allclose(rho, want, rtol=1e-12, atol=1e-10)


def test_random_configs_are_accepted_and_match_the_reference_domain():
    # every generated config validates, and rctc's box is the one the reference samples
    for seed in FAST_SEEDS + SLOW_SEEDS[::12]:
        cfg, desired = random_config(seed)
        problem = config_from_dict(cfg).problem
        dom = _domain(cfg)
        box = problem.box
        assert tuple(box.uncertain_names) == tuple(nm for nm in parameter_names(problem.n) if nm in dom)
        for nm, lo, hi in zip(box.uncertain_names, box.lo, box.hi, strict=True):
            assert (lo, hi) == pytest.approx(dom[nm], rel=1e-15, abs=0), nm
        tt = np.linspace(*cfg["trajectory"]["t_range"], 7)
        qd, dqd, ddqd = desired(tt)
        if seed % FAMILY:   # the trajectory is shared by a family: one member each
            continue
        # the closed-form derivatives of the generator == SymPy derivatives of the parsed strings
        for i, text in enumerate(cfg["trajectory"]["q_d"]):
            ex = parse_expression(text, field=f"trajectory.q_d[{i}]")
            f = sympy.lambdify(T, [ex, sympy.diff(ex, T), sympy.diff(ex, T, 2)], "numpy")
            for got, want in zip(f(tt), (qd[:, i], dqd[:, i], ddqd[:, i]), strict=True):
                np.testing.assert_allclose(np.broadcast_to(got, tt.shape), want, rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(problem.trajectory.q_d(tt), qd, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(problem.trajectory.dq_d(tt), dqd, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(problem.trajectory.ddq_d(tt), ddqd, rtol=1e-9, atol=1e-9)


# issue 10 item 1: FALSE_CERT_D1 (tests/_configs.py), its trajectory as sums of sines
FALSE_CERT_D1_DESIRED = Desired([SineSum(0.0, ((0.8147, 1, -1.5916),), (0, 1), (168, 100)),
                                 SineSum(0.0, ((0.5136, 1, 1.2243),), (0, 1), (168, 100))])


def inject_int_gradient_bug(monkeypatch):
    """Re-create the bug of issue 10 item 1 in the current rctc.bound.engine (a mutation test of this
    fuzz): a gradient that the generated program returns as a Python ``int`` -- e.g.
    ``d(dq_i)/d(de_i) = 1`` -- is treated as a structural zero, as ``isinstance(g, int)`` did."""
    import ast
    import copy

    def int_outputs(prog):
        ret = next(nd for nd in ast.walk(ast.parse(prog.source)) if isinstance(nd, ast.Return)).value

        def is_int(e):
            if isinstance(e, ast.UnaryOp) and isinstance(e.op, (ast.USub, ast.UAdd)):
                return is_int(e.operand)
            return isinstance(e, ast.Constant) and type(e.value) is int
        return [is_int(e) for e in ret.elts]

    orig = rb._build
    if not hasattr(orig(rb._structure_key(config_from_dict(FALSE_CERT_D1).problem)), "grad_nz"):
        pytest.skip("rctc.bound.engine has no structural-zero masks (pre-issue-10 code)")

    def buggy(key):
        m = copy.copy(orig(key))
        m.grad_nz = [not b for b in int_outputs(m.P_grad)]
        m.dqg_nz = [not b for b in int_outputs(m.P_dqg)]
        return m
    monkeypatch.setattr(rb, "_build", buggy)


def test_reference_reproduces_the_issue10_counterexample():
    # issue 10 item 1: at t = 0.43648, m1 = 13.50015, p2 = 8.03493, e = (2.00396, 1.31490),
    # de = (7.02000, 1.83935) "the plant gives |rho_2| = 14.839 without tau_d" (Pinocchio)
    ref = RhoReference(FALSE_CERT_D1, FALSE_CERT_D1_DESIRED)
    th = ref.full_theta({"m1": 13.50015, "p2": 8.03493})
    rho, sigma, _ = ref.rho(th, 0.43648, [2.00396, 1.31490], [7.02000, 1.83935])
    assert abs(rho[1]) == pytest.approx(14.839, abs=5e-4)
    assert sigma.tolist() == [1.0, -1.0]   # sgn(dq) at that point


@pytest.mark.slow
def test_soundness_issue10_false_cert_d1():
    # the converged bound (default work budget) on the config of issue 10 item 1, against
    # Pinocchio: no point above U_i, and U_2 >= 15.839 (the counterexample plus |tau_d| <= 1)
    out = check_bound(FALSE_CERT_D1, FALSE_CERT_D1_DESIRED, 10_001, rel_gap=0.01,
                      **({"work_budget": 20_000} if "work_budget" in _PARAMS else {}))
    res = out["result"]
    assert res.per_joint[1].upper >= 15.839
    assert res.status == "not_certified"


# found by this fuzz (an earlier generator, seed 1) on the code before the inertia fix of issue
# 10 item 2: the degenerate range l1 = [0.454684, 0.454684] != nominal 0.429744 was replaced by the
# nominal value, so the tube used mu_max = 8.309 while Pinocchio's M reaches eigenvalue 8.834
DEGENERATE_L1_DESIRED = Desired([
    SineSum(0.5742, ((0.267, 9.16, 0.06842), (0.09526, 8.358, 2.008)), (0, 1), None),
    SineSum(-0.9858, ((0.07735, 2.7, 1.9), (0.04249, 10.4, 2.232), (0.2942, 3.652, -0.1765)), (0, 1), None)])
DEGENERATE_L1 = {
    "name": "fuzz-degenerate-l1",
    "model": {"gravity": 9.81, "links": [
        {"mass": 14.2554, "length": 0.429744, "com": 0.206704, "inertia": 0.179549,
         "viscous": 0.275591, "coulomb": 4.30515},
        {"mass": 11.9322, "length": 0.596759, "com": 0.303242, "inertia": 0.0,
         "viscous": 2.03455, "coulomb": 6.00292}]},
    "uncertainty": {"tie_com": True, "params": ["l1", "v1", "v2", "m1", "I1"], "default_relative": 0.0,
                    "relative": {"v1": 0.190812, "m1": 0.163291},
                    "absolute": {"l1": [0.454684, 0.454684], "v2": [1.66039, 2.59444],
                                 "I1": [0.176191, 0.214094]}},
    "trajectory": {"q_d": [j.text() for j in DEGENERATE_L1_DESIRED.joints], "t_range": [0.0, 2.0],
                   "periodic": False},
    "disturbance": {"bound": [3.59955, 0.0]},
    "initial_error": {"e": [0.03197, 0.04025], "de": [0.09637, 0.01505]},
    "gains": {"kp": 91.991, "kv": 20.324, "k": [127.39, 177.26]},
    "simulation": {"enabled": False},
}


@pytest.mark.slow
def test_soundness_degenerate_range_off_nominal():
    out = check_bound(DEGENERATE_L1, DEGENERATE_L1_DESIRED, 10_002)
    chk = out["checker"]
    assert chk.eig[1] > 8.83   # the sampled eigenvalue that exceeded the old mu_max = 8.309
    assert out["result"].tube.mu_max >= chk.eig[1]


@pytest.mark.slow
def test_fuzz_catches_the_int_gradient_bug(monkeypatch):
    # mutation test: with the bug of issue 10 item 1 put back into rctc.bound.engine, the Pinocchio
    # points of this fuzz find the unsound U_2 = 13.946 < 15.839 on the issue's config (measured:
    # 77 of 1204 points above U_2, the worst |rho_2| = 15.285), and the fuzz's stress configs fail
    # (there rctc's own witness check usually trips first: NumericalError "witness exceeds")
    inject_int_gradient_bug(monkeypatch)
    with pytest.raises(pytest.fail.Exception, match="Pinocchio points exceed the rigorous bound"):
        check_bound(FALSE_CERT_D1, FALSE_CERT_D1_DESIRED, 0, rel_gap=0.01, work_budget=6000)
    caught = 0
    for seed in (0, 1, 2, 10):
        try:
            check_config(seed)
        except (pytest.fail.Exception, AssertionError):
            caught += 1
    assert caught >= 2, caught


# ----------------------------------------------------------------------------------------------
# The fuzz
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", FAST_SEEDS)
def test_soundness_fuzz_fast(seed):
    out = check_config(seed)
    assert out["points"] >= N_POINTS


@pytest.mark.slow
@pytest.mark.parametrize("seed", SLOW_SEEDS)
def test_soundness_fuzz_slow(seed):
    out = check_config(seed)
    assert out["points"] >= N_POINTS
