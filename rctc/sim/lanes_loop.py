"""The closed-loop RK4 kernel in structure-of-arrays "lanes" form, generated from the model's
straight-line programs (issue 15): ``simulate_lanes`` advances a block of ``CLL`` closed-loop
runs together (:func:`rctc.sim.fast.default_cl_lanes`: 32 for small programs -- four
independent 8-wide vector chains per operation --, 8 for large ones).

Layout: one work vector ``w`` per block; every per-run quantity ``v`` occupies a *slot* of
``CLL`` doubles, run ``j`` of slot ``s`` at ``w[s * CLL + j]`` (:func:`slots`).  Every generated
function is *one* loop ``for j in range(CLL)`` whose body is straight-line code with scalar
temporaries and whose loads and stores all index ``w`` at a constant plus ``j`` (so LLVM's loop
vectoriser can prove the iterations independent) and which has no branch (``&`` / ``|``
instead of ``and`` / ``or`` on per-run booleans: a loop with branches stays scalar): per
structure the controller's nominal program with the control law (``cl_control``), the plant
program with the RK4 stage derivative (``cl_stage``: ``M^-1 (tau - C dq - G - F - tau_d)`` by a
straight-line Cholesky solve, added into the RK4 sum, so no derivative is copied), the plant
program twice at the sample (``cl_sample_rho``: ``rho``, with ``v = dq`` and ``v = dq_r``)
and the deferred solve of the first stage (``cl_solve0``); unrolled over the joints the
evaluation point with sin/cos by the addition theorem (``cl_point``), the disturbance
(``cl_dist``), the metrics (``cl_metrics``) and the masked RK4 update (``cl_rk4``).  The driver
(block loop, libm sin/cos every ``SYNC`` samples and for the rare large angle steps, recording)
is :data:`rctc.sim.fast_template.LANES_LOOP_TEMPLATE`.

Every run is computed by exactly the operations of the one-run-at-a-time kernel
``simulate_batch`` in the same order (no fast-math, no contraction), so the results are its
bits (tests/test_sim_lanes.py); a run that diverges is masked (its state and metrics frozen)
while the other runs of its block continue.
"""
from __future__ import annotations

import re

from rctc.sim.numba_codegen import DYNAMICS_GROUPS, _translate, cholesky_solve_lines

__all__ = ["slots", "lanes_loop_functions", "NMET"]

NMET = 12


def slots(n: int, p: int) -> dict:
    """First slot of every quantity of the closed-loop work vector (each slot = LANES doubles)."""
    sizes = (("X", 2 * n), ("XS", 2 * n), ("KC", 2 * n), ("ACC", 2 * n), ("TAU", n),
             ("TDS", 4 * n), ("TDC", n), ("RHO", n), ("PREV", 3 * n), ("QR", n), ("SR", n),
             ("CR", n), ("Q", n), ("DQ", n), ("SG", n), ("SN", n), ("CN", n), ("M0", n * n),
             ("H0", n), ("MP", n * n), ("R0", n), ("TH", p), ("TH0", p), ("MET", NMET * n),
             ("ALV", 1), ("ST", 1))
    out, k = {}, 0
    for name, size in sizes:
        out[name] = k
        k += size
    out["NWL"] = k
    return out


def _rename(text: str, suffix: str) -> str:
    """Temporaries of a second copy of a program: ``_a12`` -> ``_a12<suffix>``."""
    return re.sub(r"\b(_[atsc]\d+)\b", rf"\g<1>{suffix}", text)


def _program(program, n: int, p: int, lanes: int, sl: dict, theta: str, v: str, suffix: str = ""):
    """``(load lines, body lines, output expressions)`` of one copy of a dynamics program inside
    the lanes loop: joint angles, velocities, signs, sines and cosines from their slots, theta
    from slot group ``theta``, ``v`` from the slot group ``v`` (``"DQ"``) or, when ``v`` is not
    a slot name, the locals ``<v>_<i>`` defined by the caller."""
    tr, exprs, loads = _translate(program, DYNAMICS_GROUPS, (n, n, n, n, p))
    body = [ln.strip() for ln in tr.lines]
    text = "\n".join(body + exprs)
    base = {"q": sl["Q"], "dq": sl["DQ"], "sg": sl["SG"], "th": sl[theta]}
    head = [f"s{i} = w[{(sl['SN'] + i) * lanes} + j]" for i in sorted(tr.used_trig)]
    head += [f"c{i} = w[{(sl['CN'] + i) * lanes} + j]" for i in sorted(tr.used_trig)]
    vname = {}
    for local, g, j in loads:
        if local not in text:
            continue
        if g == "v":
            vname[local] = f"dq_{j}" if v == "DQ" else f"{v}_{j}"
            continue
        head.append(f"{local}{'_0t' if g == 'th' and theta == 'TH0' else ''} = "
                    f"w[{(base[g] + j) * lanes} + j]")
    # the nominal program reads theta0 from its own locals; v aliases dq or the caller's locals
    ren = {}
    if theta == "TH0":
        ren.update({f"th_{j}": f"th_{j}_0t" for j in range(p)})
    ren.update(vname)

    def sub(s: str) -> str:
        if ren:
            s = re.sub(r"\b(th_\d+|v_\d+)\b", lambda m: ren.get(m.group(1), m.group(1)), s)
        return _rename(s, suffix) if suffix else s

    need_dq = [f"dq_{j} = w[{(sl['DQ'] + j) * lanes} + j]" for j in range(n)
               if v == "DQ" and any(f"v_{j}" == k for k in vname) and f"dq_{j}" not in text]
    return head + need_dq, [sub(b) for b in body], [sub(e) for e in exprs]


def _hoist(n: int) -> list:
    """Per-call scalars read before the lanes loop (the same for every run of the block)."""
    lines = [f"dd_{i} = des[di, {2 * n + i}]" for i in range(n)]
    return lines


def _loop(name: str, args: str, pre: list, body: list, lanes: int, inline: bool) -> str:
    deco = "@njit(**_JITI)" if inline else "@njit(**_JIT)"
    out = [deco, f"def {name}({args}):"] + [f"    {ln}" for ln in pre]
    out += [f"    for j in range({lanes}):"] + [f"        {ln}" for ln in body]
    return "\n".join(out) + "\n"


def _control(nominal, n: int, p: int, lanes: int, sl: dict, inline: bool) -> str:
    """``cl_control``: the nominal program at the stage state; stores ``M0``, ``h0 = C0 dq + G0 +
    F0`` (for rho) and, when ``upd``, the control law's torque clipped to ``+-tmax`` -- the
    operations of ``simulate_batch`` in its order."""
    L = lanes
    ld, body, ex = _program(nominal, n, p, lanes, sl, "TH0", "DQ")
    nn = n * n
    pre = _hoist(n)
    for i in range(n):
        pre += [f"kp_{i} = cp[{i}]", f"kv_{i} = cp[{n + i}]", f"kk_{i} = cp[{2 * n + i}]",
                f"gm_{i} = cp[{3 * n + i}]", f"tm_{i} = tmax[{i}]"]
    pre += [f"ssign = cp[{4 * n}]", f"phi = cp[{4 * n + 1}]", "robust = kind == 1 or kind == 2",
            "pdg = kind == 3"]
    b = ld + body
    b += [f"e_{i} = w[{(sl['XS'] + i) * L} + j]" for i in range(n)]
    b += [f"de_{i} = w[{(sl['XS'] + n + i) * L} + j]" for i in range(n)]
    for i in range(n):
        for jj in range(n):
            b.append(f"m0_{i}_{jj} = {ex[i * n + jj]}")
            b.append(f"w[{(sl['M0'] + i * n + jj) * L} + j] = m0_{i}_{jj}")
        b.append(f"h0_{i} = (({ex[nn + i]}) + ({ex[nn + n + i]})) + ({ex[nn + 2 * n + i]})")
        b.append(f"w[{(sl['H0'] + i) * L} + j] = h0_{i}")
    b += [f"a_{i} = (dd_{i} - kp_{i} * e_{i}) - kv_{i} * de_{i}" for i in range(n)]
    for i in range(n):
        s = f"h0_{i}"
        for jj in range(n):
            s = f"({s} + m0_{i}_{jj} * a_{jj})"
        b += [f"s_{i} = {s}", f"S_{i} = gm_{i} * e_{i} + de_{i}",
              f"rr_{i} = S_{i} / phi",
              f"rr_{i} = 1.0 if rr_{i} > 1.0 else (-1.0 if rr_{i} < -1.0 else rr_{i})",
              f"sg_{i}_ = 1.0 if S_{i} > 0.0 else (-1.0 if S_{i} < 0.0 else 0.0)",
              f"rb_{i} = sg_{i}_ if kind == 1 else rr_{i}",
              f"s_{i} = (s_{i} + ssign * kk_{i} * rb_{i}) if robust else s_{i}",
              f"s_{i} = (((-kp_{i}) * e_{i} - kv_{i} * de_{i}) + ({ex[nn + n + i]})) if pdg else s_{i}",
              f"s_{i} = tm_{i} if s_{i} > tm_{i} else (-tm_{i} if s_{i} < -tm_{i} else s_{i})",
              f"t_{i} = w[{(sl['TAU'] + i) * L} + j]",
              f"w[{(sl['TAU'] + i) * L} + j] = s_{i} if upd else t_{i}"]
    return _loop("cl_control", "w, des, di, cp, tmax, kind, upd", pre, b, lanes, inline)


def _stage_pre(n: int, lanes: int, sl: dict) -> list:
    """Per-call scalars of a stage derivative: ``des`` row and the RK4 weight of the stage
    (first / 2 / 1)."""
    return _hoist(n) + ["f0 = st == 0", "wk = 2.0 if st == 1 or st == 2 else 1.0"]


def _solve_into_k(n: int, lanes: int, sl: dict, M, r) -> list:
    """Cholesky solve of ``M x = r``, the stage derivative ``k = (de, x - ddq_d)`` into slot
    ``KC`` (the next stage's point) and into the RK4 sum of slot ``ACC``: ``k`` at the first
    stage, ``ACC + 2 k`` at the second and third, ``ACC + 1 k`` at the fourth -- the additions of
    ``((k1 + 2 k2) + 2 k3) + k4`` in that order (``1.0 * k`` is ``k`` exactly: the same bits as
    summing the four stored ``k``).  ``ACC`` is loaded unconditionally (a select, not a masked
    load: the slot is always initialised)."""
    L = lanes
    lines = cholesky_solve_lines(n, M, r, list(range(n)), lambda s: f"_sol{s}")
    ks = [f"w[{(sl['XS'] + n + i) * L} + j]" for i in range(n)] + [f"_sol{i} - dd_{i}" for i in range(n)]
    for i, k in enumerate(ks):
        acc = f"w[{(sl['ACC'] + i) * L} + j]"
        lines += [f"_k{i} = {k}", f"w[{(sl['KC'] + i) * L} + j] = _k{i}", f"_ao{i} = {acc}",
                  f"{acc} = _k{i} if f0 else _ao{i} + wk * _k{i}"]
    return lines


def _stage(plant, n: int, p: int, lanes: int, sl: dict, inline: bool) -> str:
    """``cl_stage``: plant program at the stage state, ``r = tau - C dq - G - F - tau_d``, solve."""
    L = lanes
    ld, body, ex = _program(plant, n, p, lanes, sl, "TH", "DQ")
    nn = n * n
    b = ld + body
    r = [f"((((w[{(sl['TAU'] + i) * L} + j] - ({ex[nn + i]})) - ({ex[nn + n + i]})) - "
         f"({ex[nn + 2 * n + i]})) - w[{(sl['TDC'] + i) * L} + j])" for i in range(n)]
    M = [[ex[i * n + jj] for jj in range(n)] for i in range(n)]
    b += _solve_into_k(n, lanes, sl, M, r)
    return _loop("cl_stage", "w, des, di, st", _stage_pre(n, lanes, sl), b, lanes, inline)


def _sample_rho(plant, n: int, p: int, lanes: int, sl: dict, inline: bool) -> str:
    """``cl_sample_rho``: at the sample, the plant program with ``v = dq`` (``M``, ``C dq``, ``G``,
    ``F``) and with ``v = dq_r = dq_d - gamma e`` (``C dq_r``); ``rho`` without ``tau_d`` in
    ``simulate_batch``'s order; stores ``M`` (slot ``MP``) and ``tau - C dq - G - F`` (``R0``)
    for the deferred first-stage solve."""
    L = lanes
    ld1, body1, ex1 = _program(plant, n, p, lanes, sl, "TH", "DQ")
    ld2, body2, ex2 = _program(plant, n, p, lanes, sl, "TH", "vr", suffix="_r")
    nn = n * n
    pre = _hoist(n) + [f"dqd_{i} = des[di, {n + i}]" for i in range(n)]
    pre += [f"gm_{i} = cp[{3 * n + i}]" for i in range(n)]
    b = sorted(set(ld1) | set(ld2), key=lambda s: (s.split(" = ")[1], s))
    b += [f"x_{i} = w[{(sl['X'] + i) * L} + j]" for i in range(n)]
    b += [f"xv_{i} = w[{(sl['X'] + n + i) * L} + j]" for i in range(n)]
    b += [f"vr_{i} = dqd_{i} - gm_{i} * x_{i}" for i in range(n)]
    b += body1 + body2
    for i in range(n):
        s = (f"((({ex2[nn + i]}) + ({ex1[nn + n + i]})) + ({ex1[nn + 2 * n + i]})) - "
             f"w[{(sl['H0'] + i) * L} + j]")
        for jj in range(n):
            s = (f"({s} + (({ex1[i * n + jj]}) * (dd_{jj} - gm_{jj} * xv_{jj}) - "
                 f"w[{(sl['M0'] + i * n + jj) * L} + j] * dd_{jj}))")
        b.append(f"w[{(sl['RHO'] + i) * L} + j] = {s}")
        b.append(f"w[{(sl['R0'] + i) * L} + j] = (((w[{(sl['TAU'] + i) * L} + j] - ({ex1[nn + i]})) - "
                 f"({ex1[nn + n + i]})) - ({ex1[nn + 2 * n + i]}))")
        for jj in range(i + 1):
            b.append(f"w[{(sl['MP'] + i * n + jj) * L} + j] = {ex1[i * n + jj]}")
    return _loop("cl_sample_rho", "w, des, di, cp", pre, b, lanes, inline)


def _solve0(n: int, lanes: int, sl: dict, inline: bool) -> str:
    """``cl_solve0``: the first stage's solve from the stored ``M`` and ``R0 - tau_d``."""
    L = lanes
    M = [[f"w[{(sl['MP'] + i * n + jj) * L} + j]" if jj <= i else None for jj in range(n)]
         for i in range(n)]
    r = [f"(w[{(sl['R0'] + i) * L} + j] - w[{(sl['TDC'] + i) * L} + j])" for i in range(n)]
    return _loop("cl_solve0", "w, des, di, st", _stage_pre(n, lanes, sl), _solve_into_k(n, lanes, sl, M, r),
                 lanes, inline)


_SIN_D = ("d * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0 "
          "+ d2 * (1.0 / 362880.0)))))")
_COS_D = "1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))))"


def _point(n: int, lanes: int, sl: dict) -> str:
    """``cl_point``: the evaluation point of a stage -- ``xs = x`` (``first``) or ``x + c k``
    (``k``: the previous stage's derivative, slot ``KC``), ``q = q_d + e``, ``dq = dq_d + de``,
    ``sign(dq)``, and sin/cos of ``q`` from those of the sample's ``q_r`` (addition theorem,
    Taylor series of the difference, ``trig_from``'s expressions); returns how many lanes need
    libm (``|q - q_r| >= 0.05`` or not finite: :func:`cl_trig_fix`)."""
    L = lanes

    def W(s, i):
        return f"w[{(sl[s] + i) * L} + j]"

    pre = [f"qd_{i} = des[di, {i}]" for i in range(n)] + [f"dqd_{i} = des[di, {n + i}]" for i in range(n)]
    pre += ["nbad = 0"]
    b = []
    for i in range(2 * n):   # KC loaded unconditionally (always initialised): a select, no masked load
        b += [f"xo_{i} = {W('X', i)}", f"ko_{i} = {W('KC', i)}",
              f"xs_{i} = xo_{i} if first else xo_{i} + c * ko_{i}", f"{W('XS', i)} = xs_{i}"]
    for i in range(n):
        b += [f"qv = qd_{i} + xs_{i}", f"dv = dqd_{i} + xs_{n + i}", f"{W('Q', i)} = qv",
              f"{W('DQ', i)} = dv",
              f"{W('SG', i)} = 1.0 if dv > 0.0 else (-1.0 if dv < 0.0 else 0.0)",
              f"d = qv - {W('QR', i)}", "d2 = d * d", f"sd = {_SIN_D}", f"cd = {_COS_D}",
              f"sr = {W('SR', i)}", f"cr = {W('CR', i)}", f"{W('SN', i)} = sr * cd + cr * sd",
              f"{W('CN', i)} = cr * cd - sr * sd", "nbad += 0 if abs(d) < 0.05 else 1"]
    return _loop("cl_point", "w, des, di, c, first", pre, b, lanes, True).rstrip() + "\n    return nbad\n"


def _keep(n: int, lanes: int, sl: dict) -> str:
    """``cl_keep``: the sample's ``q``, sin, cos become the reference of the next points."""
    L = lanes
    b = []
    for i in range(n):
        for dst, src in (("QR", "Q"), ("SR", "SN"), ("CR", "CN")):
            b.append(f"w[{(sl[dst] + i) * L} + j] = w[{(sl[src] + i) * L} + j]")
    return _loop("cl_keep", "w", [], b, lanes, True)


def _tdc(n: int, lanes: int, sl: dict) -> str:
    """``cl_tdc``: this stage's ``tau_d`` (slot group ``TDS + st n``) into slot ``TDC``, every
    offset a constant (a load at a per-call offset inside the large stage loop needs run-time
    alias checks: LLVM leaves such a loop scalar for large programs -- measured on the Panda)."""
    L = lanes
    out = ["@njit(**_JITI)", "def cl_tdc(w, st):"]
    for st in range(4):
        out += [f"    {'if' if st == 0 else 'elif'} st == {st}:", f"        for j in range({L}):"]
        out += [f"            w[{(sl['TDC'] + i) * L} + j] = w[{(sl['TDS'] + st * n + i) * L} + j]"
                for i in range(n)]
    return "\n".join(out) + "\n"


def _dist(n: int, lanes: int, sl: dict) -> str:
    """``cl_dist``: ``tau_d`` at the sample (worst case ``d sign(rho)``, the table, or none),
    ``rho += tau_d``, and ``tau_d`` of the four stages (slots ``TDS``)."""
    L = lanes
    pre = ["tab = dist_mode == 1 and n < nsteps", "wc = dist_mode == 2", "tb = dist_mode == 1"]
    for i in range(n):
        pre += [f"d0_{i} = dist[0, {i}]", f"dn_{i} = dist[2 * n, {i}] if tb else 0.0",
                f"dh_{i} = dist[2 * n + 1, {i}] if tab else 0.0",
                f"d1_{i} = dist[2 * n + 2, {i}] if tab else 0.0"]
    b = []
    for i in range(n):
        b += [f"r = w[{(sl['RHO'] + i) * L} + j]", "sr = 1.0 if r > 0.0 else (-1.0 if r < 0.0 else 0.0)",
              f"td = d0_{i} * sr if wc else (dn_{i} if tb else 0.0)",
              f"w[{(sl['RHO'] + i) * L} + j] = r + td", f"w[{(sl['TDS'] + i) * L} + j] = td",
              f"w[{(sl['TDS'] + n + i) * L} + j] = dh_{i} if tab else td",
              f"w[{(sl['TDS'] + 2 * n + i) * L} + j] = dh_{i} if tab else td",
              f"w[{(sl['TDS'] + 3 * n + i) * L} + j] = d1_{i} if tab else td"]
    return _loop("cl_dist", "w, dist_mode, dist, n, nsteps", pre, b, lanes, True)


#: (index, new value when the condition holds, condition); m = old value.  The conditions use
#: ``&`` (both sides evaluated, no side effects: the values of ``and``) so that the lanes loop has
#: no branch and vectorises; ``a``, ``an``, ``tail`` are booleans
_METRIC_UPDATES = (
    (0, "m + 0.5 * dt * (ae + p0)", "an"), (1, "m + 0.5 * dt * (ae * ae + p0 * p0)", "an"),
    (2, "m + 0.5 * dt * (t * ae + (t - dt) * p0)", "an"), (3, "ae", "a & (ae > m)"),
    (4, "ade", "a & (ade > m)"), (5, "aS", "a & (aS > m)"), (6, "aS", "a & tail & (aS > m)"),
    (7, "t", "a & (aS > sti)"), (8, "m + abs(tau - p2)", "an"), (9, "m + 1.0", "an & (S * p1 < 0)"),
    (10, "abs(tau)", "a & (abs(tau) > m)"), (11, "ar", "a & (ar > m)"))


def _metrics(n: int, lanes: int, sl: dict) -> str:
    """``cl_metrics``: the metrics at ``t_n`` of the alive lanes (``simulate_batch``'s updates and
    order), then ``|e|``, ``S``, ``tau`` of this sample for the next one."""
    L = lanes

    def W(s, i):
        return f"w[{(sl[s] + i) * L} + j]"

    pre = ["nz = n > 0", "tail = n >= tail_start"]
    pre += [f"g_{i} = cp[{3 * n + i}]" for i in range(n)] + [f"st_{i} = stol[{i}]" for i in range(n)]
    b = [f"a = {W('ALV', 0)} > 0.0", "an = a & nz"]
    for i in range(n):
        b += [f"e = {W('X', i)}", "ae = abs(e)", f"ade = abs({W('X', n + i)})",
              f"S = g_{i} * e + {W('X', n + i)}",
              "aS = abs(S)", f"tau = {W('TAU', i)}", f"p0 = {W('PREV', i)}", f"p1 = {W('PREV', n + i)}",
              f"p2 = {W('PREV', 2 * n + i)}", f"ar = abs({W('RHO', i)})", f"sti = st_{i}"]
        for k, new, cond in _METRIC_UPDATES:
            b += [f"m = {W('MET', k * n + i)}", f"{W('MET', k * n + i)} = ({new}) if ({cond}) else m"]
        b += [f"{W('PREV', i)} = ae", f"{W('PREV', n + i)} = S", f"{W('PREV', 2 * n + i)} = tau"]
    return _loop("cl_metrics", "w, cp, stol, n, t, dt, tail_start", pre, b, lanes, True)


def _rk4(n: int, lanes: int, sl: dict) -> str:
    """``cl_rk4``: ``x_{n+1}`` of the alive lanes; a lane whose new state is not finite or exceeds
    ``abort_e`` stops (status ``n + 1`` in slot ``ST``, its last state kept); returns the number
    of lanes still alive."""
    L = lanes

    def W(s, i):
        return f"w[{(sl[s] + i) * L} + j]"

    pre = ["h = dt / 6.0", "alive = 0", "stn = n + 1.0"]
    b = [f"a = {W('ALV', 0)} > 0.0", "bad = False"]
    for i in range(2 * n):   # ACC: ((k1 + 2 k2) + 2 k3) + k4, summed by the stages (_solve_into_k)
        b += [f"xn_{i} = {W('X', i)} + h * {W('ACC', i)}", f"bad = bad | (not (abs(xn_{i}) <= abort_e))"]
    b += ["ok = a & (not bad)"]
    b += [f"{W('X', i)} = xn_{i} if ok else {W('X', i)}" for i in range(2 * n)]
    b += [f"{W('ST', 0)} = stn if (a & bad) else {W('ST', 0)}", f"{W('ALV', 0)} = 1.0 if ok else 0.0",
          "alive += 1 if ok else 0"]
    return _loop("cl_rk4", "w, dt, abort_e, n", pre, b, lanes, True).rstrip() + "\n    return alive\n"


def lanes_loop_functions(plant, nominal, n: int, p: int, lanes: int, inline: bool) -> str:
    """The generated functions of ``simulate_lanes``: per structure ``cl_control``, ``cl_stage``,
    ``cl_sample_rho``, ``cl_solve0`` (``inline``: numba inlines them into the driver -- small
    programs: no call overhead; large ones are called, their body dominates) and, unrolled over
    the joints so that every slot is a constant offset, ``cl_point``, ``cl_keep``, ``cl_tdc``,
    ``cl_dist``, ``cl_metrics``, ``cl_rk4`` (always inlined)."""
    sl = slots(n, p)
    parts = [_control(nominal, n, p, lanes, sl, inline), _stage(plant, n, p, lanes, sl, inline),
             _sample_rho(plant, n, p, lanes, sl, inline), _solve0(n, lanes, sl, inline),
             _point(n, lanes, sl), _keep(n, lanes, sl), _tdc(n, lanes, sl), _dist(n, lanes, sl),
             _metrics(n, lanes, sl), _rk4(n, lanes, sl)]
    return "\n\n".join(parts)
