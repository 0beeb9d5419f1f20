"""Reproduction of the paper's Tables 1-2 and Figures 1-2 (Section 5), under stated interpretations.

The paper leaves its simulation setup open: which parameters vary and in which direction ("varying
the parameters ... by 15 % of their nominal"), the IAE horizon ``t_f`` of eq. (36), when the
``sin t`` disturbance starts ("At second 3"), whether Table 2 keeps the parameter variation, the
initial state, and whether the plant is the printed eq. (37) (whose Coriolis coefficients ``b, z``
differ from the Euler-Lagrange ones, see ``reports/model-audit.md``).  :data:`INTERPRETATIONS` lists
the readings we run; each gives both tables, and :func:`reproduce_paper` reports the paper's numbers
next to ours, the differences, and which reading comes closest (mean ``|ln(ours/paper)|`` over
the eight numbers).

Controllers: "Proposed" = robust CTC eqs. (11)-(13) with the corrected sign (DESIGN.md), ``kp = 5,
kv = 3, k = 15``; "CTC" = eq. (8) with ``kp = 5, kv = 3``.  Simulation: :func:`rctc.sim.simulate`
(RK4, sampled-and-held control, ``dt = 1e-4`` s by default).  Units: SI.

References
----------
Ahmed, Mary, Jasim, Section 5, eqs. (36)-(39), Tables 1-2, Figures 1-2.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rctc.errors import InputError
from rctc.model.planar import derive_dynamics
from rctc.papers.ahmed_robust_ctc.eq37 import printed_eq37
from rctc.problem.core import Problem
from rctc.sim.closed_loop import Disturbance, DynamicsExpressions, simulate
from rctc.sim.controllers import ComputedTorque, RobustComputedTorque

__all__ = [
    "INTERPRETATIONS",
    "PAPER_TABLES",
    "SCORE_DEFINITION",
    "Interpretation",
    "ReproductionResult",
    "plot_figures",
    "printed_model",
    "reproduce_paper",
    "score_against_paper",
]

#: The paper's IAE values: {table: {controller: (link 1, link 2)}}.
PAPER_TABLES = {
    "table1": {"Proposed": (0.3464, 0.0419), "CTC": (2.1859, 1.7772)},
    "table2": {"Proposed": (0.4679, 0.0485), "CTC": (2.7099, 2.2542)},
}
#: How a reading is scored against the paper (also in the JSON ``settings.score``).
SCORE_DEFINITION = ("mean |ln(ours / paper)| over the 8 table entries (0 = exact; ln 2 = off by a "
                    "factor 2 on average); score_ctc_only: CTC entries")
_TABLE_TITLES = {"table1": "Table 1 (system uncertainty)", "table2": "Table 2 (disturbance rejection)"}


def printed_model() -> DynamicsExpressions:
    """The two-link model exactly as printed in eq. (37), in the parameter symbols of
    :func:`rctc.model.derive_dynamics` (``lc_i`` in ``G``; ``b = 2 m2 l1 l2 sin q2``,
    ``z = m1 l1 l2 sin q2``, ``C = [[-2b dq2, -z dq2], [b dq1, 0]]``)."""
    sd = derive_dynamics(2)
    pr = printed_eq37(sd)
    M, C, G, F = pr["M"], pr["C"], pr["G"], pr["F"]
    return DynamicsExpressions(tuple(sd.q), tuple(sd.dq), tuple(sd.theta), M, C, G, F,
                               "printed eq. (37)")


@dataclass(frozen=True)
class Interpretation:
    """One reading of the paper's Section 5 setup.

    Parameters
    ----------
    name : str
        Short identifier.
    description : str
    model : {"derived", "printed"}
        Plant *and* controller model: Euler-Lagrange (Christoffel C) or eq. (37) as printed.
    factors : dict name -> factor
        True parameter = factor x nominal for these uncertain parameters (others nominal; ``lc``
        follows ``l``); the special value ``"worst_ctc"`` picks the box vertex with the largest
        CTC IAE (sum over links) for Table 1.
    initial : {"on_trajectory", "at_rest"}
        ``e(0) = de(0) = 0``, or the robot at rest at ``q = 0`` (``de(0) = -dq_d(0) = -2 pi``).
    t_final : float
        IAE horizon [s].
    disturbance_start : float
        ``tau_d = sin t`` on both joints for ``t >= disturbance_start`` (Table 2).
    table2_varied : bool
        Table 2 keeps the parameter variation (else nominal plant + disturbance).
    sign_convention : {"corrected", "printed"}
        Of the proposed law.
    k : float, optional
        Switching gain of the proposed law for this reading (default: the ``k`` of
        :func:`reproduce_paper`, the paper's 15).
    """

    name: str
    description: str
    model: str = "derived"
    factors: object = None
    initial: str = "on_trajectory"
    t_final: float = 5.0
    disturbance_start: float = 3.0
    table2_varied: bool = True
    sign_convention: str = "corrected"
    k: float | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "model": self.model,
                "factors": self.factors, "initial": self.initial, "t_final": self.t_final,
                "disturbance_start": self.disturbance_start, "table2_varied": self.table2_varied,
                "sign_convention": self.sign_convention, "k": self.k}


_ALL = ("m1", "m2", "l1", "l2", "v1", "v2", "p1", "p2")
_PLUS = {p: 1.15 for p in _ALL}
_MINUS = {p: 0.85 for p in _ALL}

#: The readings that are run by default.
INTERPRETATIONS: tuple[Interpretation, ...] = (
    Interpretation("A_plus15", "all of m, l, v, p at +15 %; zero initial error; t_f = 5 s; "
                   "sin t from t = 3 s on top of the variation", factors=_PLUS),
    Interpretation("B_minus15", "all of m, l, v, p at -15 %; otherwise as A", factors=_MINUS),
    Interpretation("C_plus15_at_rest", "as A, robot at rest at q = 0 (de(0) = -2 pi rad/s)",
                   factors=_PLUS, initial="at_rest"),
    Interpretation("D_plus15_T10", "as A with t_f = 10 s", factors=_PLUS, t_final=10.0),
    Interpretation("E_masses_plus15", "only m1, m2 at +15 % (payload); otherwise as A",
                   factors={"m1": 1.15, "m2": 1.15}),
    Interpretation("F_worst_vertex", "the box vertex with the largest CTC IAE; otherwise as A",
                   factors="worst_ctc"),
    Interpretation("G_printed_plus15", "printed eq. (37) as plant and controller model; +15 %; "
                   "otherwise as A", model="printed", factors=_PLUS),
    Interpretation("H_printed_at_rest", "printed eq. (37); +15 %; at rest as C", model="printed",
                   factors=_PLUS, initial="at_rest"),
    Interpretation("I_table2_nominal", "as A, but Table 2 = nominal plant + sin t from t = 3 s "
                   "(disturbance only)", factors=_PLUS, table2_varied=False),
    Interpretation("J_printed_sign", "as A with the robust term's sign as printed (+k sign S)",
                   factors=_PLUS, sign_convention="printed"),
    Interpretation("K_at_rest_k_certified", "as C, but with k = 440 N m (above the certified "
                   "k* = 438.8 of rctc.bound.engine for the paper's box, not the paper's k = 15)",
                   factors=_PLUS, initial="at_rest", k=440.0),
    Interpretation("L_printed_at_rest_k440", "as H (printed eq. 37, at rest), with k = 440 N m",
                   model="printed", factors=_PLUS, initial="at_rest", k=440.0),
)


@dataclass(eq=False)
class ReproductionResult:
    """Outcome of :func:`reproduce_paper`.

    ``runs``: one dict per interpretation with ``tables`` (JSON rows), ``score`` (mean
    ``|ln(ours/paper)|`` over the eight numbers, symmetric in over/under-estimation) and the
    simulation metadata; ``closest``: the name of the run with the smallest score; ``tables``:
    the closest run's tables.
    """

    runs: list
    closest: str
    tables: list
    settings: dict
    traces: dict = field(default_factory=dict, repr=False)
    elapsed_seconds: float = 0.0

    def to_dict(self) -> dict:
        return {"tables": self.tables, "closest": self.closest, "settings": self.settings,
                "paper": PAPER_TABLES, "interpretations": self.runs,
                "elapsed_seconds": self.elapsed_seconds}

    def summary_lines(self) -> list:
        """What ``rctc reproduce`` prints about the scores: the definition, then one line per run
        (best first), the closest reading marked."""
        lines = ["score = " + SCORE_DEFINITION,
                 f"closest interpretation: {self.closest} (smallest score)"]
        for r in sorted(self.runs, key=lambda r: (r["score"], r["name"])):
            mark = "*" if r["name"] == self.closest else " "
            lines.append(f"{mark} {r['name']:<24} score {r['score']:.3f} (factor "
                         f"{np.exp(r['score']):.2f} on average), CTC rows only {r['score_ctc_only']:.3f}")
        return lines

    def markdown_table(self, run: dict | None = None) -> str:
        run = run or next(r for r in self.runs if r["name"] == self.closest)
        lines = ["| table | controller | link | IAE (ours) | IAE (paper) | difference | rel. |",
                 "|---|---|---|---|---|---|---|"]
        for tb in run["tables"]:
            for row in tb["rows"]:
                lines.append(f"| {tb['name']} | {row['controller']} | {row['link']} | "
                             f"{row['iae']:.4f} | {row['paper']:.4f} | {row['difference']:+.4f} | "
                             f"{row['relative_difference']:+.1%} |")
        return "\n".join(lines)


def _theta_for(problem: Problem, factors) -> np.ndarray:
    box = problem.box
    x = box.nominal_uncertain.copy()
    for name, f in (factors or {}).items():
        if name not in box.uncertain_names:
            raise InputError("interpretation.factors", f"names among {list(box.uncertain_names)}",
                             name)
        x[box.uncertain_names.index(name)] *= float(f)
    return box.full(x)


def _rows(table: str, iae: dict) -> list:
    rows = []
    for ctrl in ("Proposed", "CTC"):
        for link in (1, 2):
            ours = float(iae[ctrl][link - 1])
            ref = PAPER_TABLES[table][ctrl][link - 1]
            rows.append({"controller": ctrl, "link": link, "iae": ours, "paper": ref,
                         "difference": ours - ref, "relative_difference": (ours - ref) / ref})
    return rows


def score_against_paper(tables: list, controllers=("Proposed", "CTC")) -> float:
    """:data:`SCORE_DEFINITION`: mean ``|ln(ours / paper)|`` over the rows of ``tables`` (the
    JSON tables of :func:`reproduce_paper`) whose controller is in ``controllers``; an IAE below
    1e-6 counts as 1e-6 (the logarithm stays finite)."""
    logs = [abs(np.log(max(row["iae"], 1e-6) / row["paper"])) for tb in tables for row in tb["rows"]
            if row["controller"] in controllers]
    return float(np.mean(logs))


def reproduce_paper(*, interpretations=None, dt: float = 1e-4, k: float = 15.0,
                    control_update: str = "zoh", record_every: int = 10,
                    backend: str = "auto") -> ReproductionResult:
    """Run every interpretation and compare with Tables 1-2 of the paper.

    Parameters
    ----------
    interpretations : sequence of Interpretation, optional
        Default :data:`INTERPRETATIONS`.
    dt : float
        RK4 step and controller sampling period [s].
    k : float
        Switching gain of the proposed law (paper: 15).

    Returns
    -------
    ReproductionResult
        ``traces[name]`` holds recorded runs (for the figures).
    """
    started = time.perf_counter()
    interps = tuple(INTERPRETATIONS if interpretations is None else interpretations)
    base = Problem.paper()
    models = {"derived": None, "printed": None}
    runs, traces = [], {}
    for it in interps:
        if it.model not in models:
            raise InputError("interpretation.model", "'derived' or 'printed'", it.model)
        if it.model == "printed" and models["printed"] is None:
            models["printed"] = printed_model()
        plant = models[it.model]
        ctrls = {"Proposed": RobustComputedTorque(base.gains.kp, base.gains.kv,
                                                  k if it.k is None else it.k, it.sign_convention),
                 "CTC": ComputedTorque(base.gains.kp, base.gains.kv)}
        de0 = -base.trajectory.dq_d(0.0) if it.initial == "at_rest" else np.zeros(2)
        e0 = -base.trajectory.q_d(0.0) if it.initial == "at_rest" else np.zeros(2)
        if it.factors == "worst_ctc":
            V = base.box.full(base.box.vertices())
            r = simulate(base, ctrls["CTC"], V, t_final=it.t_final, dt=max(dt, 5e-4), e0=e0,
                         de0=de0, record=False, plant=plant, nominal=plant, backend=backend)
            j = int(np.argmax(np.where(r.ok, r.iae.sum(1), -np.inf)))
            th = V[j]
            factors = {u: float(th[base.box.names.index(u)] / base.box.nominal[base.box.names.index(u)])
                       for u in base.box.uncertain_names}
        else:
            th = _theta_for(base, it.factors)
            factors = dict(it.factors or {})
        dist = Disturbance.paper(it.disturbance_start)
        iae = {"table1": {}, "table2": {}}
        tr = {}
        for table in ("table1", "table2"):
            theta = th if (table == "table1" or it.table2_varied) else base.box.nominal
            for name, ctrl in ctrls.items():
                res = simulate(base, ctrl, theta, t_final=it.t_final, dt=dt, e0=e0, de0=de0,
                               disturbance=dist if table == "table2" else None,
                               control_update=control_update, record_every=record_every,
                               plant=plant, nominal=plant, backend=backend)
                iae[table][name] = res.iae[0]
                tr[(table, name)] = {"t": res.t, "q": res.q[:, 0], "q_d": res.q_d,
                                     "e": res.e[:, 0], "tau": res.tau[:, 0],
                                     "status": str(res.status[0]),
                                     "max_abs_rho": res.max_abs_rho[0].tolist(),
                                     "peak_tau": res.peak_tau[0].tolist(),
                                     "reaching_time": float(res.reaching_time[0])}
        tables = [{"name": tb, "title": _TABLE_TITLES[tb], "interpretation": it.name,
                   "rows": _rows(tb, iae[tb])} for tb in ("table1", "table2")]
        runs.append({"name": it.name, "interpretation": it.to_dict() | {"factors": factors},
                     "tables": tables, "score": score_against_paper(tables),
                     "score_ctc_only": score_against_paper(tables, controllers=("CTC",)),
                     "status": {f"{tb}/{c}": tr[(tb, c)]["status"] for tb, c in tr},
                     "max_abs_rho": {f"{tb}/{c}": tr[(tb, c)]["max_abs_rho"] for tb, c in tr},
                     "peak_tau": {f"{tb}/{c}": tr[(tb, c)]["peak_tau"] for tb, c in tr}})
        traces[it.name] = tr
    best = min(runs, key=lambda r: r["score"])
    settings = {"dt": dt, "k": k, "kp": base.gains.kp, "kv": base.gains.kv,
                "control_update": control_update, "trajectory": list(base.trajectory.expressions),
                "metric": "IAE = int_0^t_f |e_i| dt (eq. 36), trapezoidal on the step grid",
                "score": SCORE_DEFINITION}
    return ReproductionResult(runs, best["name"], best["tables"], settings, traces,
                              time.perf_counter() - started)


def plot_figures(result: ReproductionResult, directory, run_name: str | None = None) -> list:
    """Figures 1 and 2 (PNG): joint angles with the desired one, and errors, Proposed vs CTC.

    Drawn with the :class:`matplotlib.figure.Figure` object API (no pyplot state, no backend
    switch); the legends sit outside the axes, so they never cover data.  Returns the paths.
    """
    # local import: matplotlib.figure costs 1.5-2.2 s to import here (python -X importtime,
    # measured under load), and only this function needs it
    from matplotlib.figure import Figure

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    run_name = run_name or result.closest
    tr = result.traces[run_name]
    out = []
    for fig_no, table in ((1, "table1"), (2, "table2")):
        fig = Figure(figsize=(12, 7))
        ax = fig.subplots(2, 2, sharex=True)
        for j in range(2):
            a = tr[(table, "Proposed")]
            b = tr[(table, "CTC")]
            ax[0, j].plot(a["t"], a["q_d"][:, j], "k--", lw=1.2, label="desired $q_d$")
            ax[0, j].plot(a["t"], a["q"][:, j], lw=1.2, label="Proposed (robust CTC)")
            ax[0, j].plot(b["t"], b["q"][:, j], lw=1.2, label="CTC")
            ax[0, j].set_ylabel(f"$q_{j + 1}$ [rad]")
            ax[0, j].set_title(f"Link {j + 1}")
            ax[1, j].plot(a["t"], a["e"][:, j], lw=1.2, label="Proposed")
            ax[1, j].plot(b["t"], b["e"][:, j], lw=1.2, label="CTC")
            ax[1, j].set_ylabel(f"$e_{j + 1}$ [rad]")
            ax[1, j].set_xlabel("t [s]")
            for r in (0, 1):
                ax[r, j].grid(alpha=0.3)
        ax[0, 1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
        ax[1, 1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
        what = "system uncertainty" if fig_no == 1 else "disturbance rejection (sin t from t = 3 s)"
        fig.suptitle(f"Fig. {fig_no} reproduced: {what} — interpretation {run_name}")
        fig.tight_layout()
        path = directory / f"paper-fig{fig_no}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        out.append(path)
    return out
