"""The certificate document: constants of the format, the :class:`Certificate` object, the JSON
helpers (plain types, no non-finite numbers, no wall-clock timings), the checksum, the schema and
reading/writing files.

A certificate is a JSON object (schema ``rctc/certificate/schema/certificate.schema.json``, draft
2020-12).  Its bytes are a deterministic function of the resolved config (sorted keys, shortest
round-trip floats); only ``timestamp`` varies, and ``SOURCE_DATE_EPOCH`` pins it.
"""
from __future__ import annotations

import copy
import datetime as _dt
import json
import math
import os
import tempfile
from dataclasses import dataclass
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np

from rctc import __version__, jsonio
from rctc.budgets import DEFAULT_WORK_BUDGET
from rctc.errors import InputError

SCHEMA_VERSION = "2.0"
_MAX_BYTES = 3_000_000
STEPS = ("model_audit", "inertia", "bound", "simulation")
_PASS = "passed"
#: the three outcomes of a certificate, and the exit code of ``rctc certify`` for each
VERDICTS = ("certified", "not_certified", "inconclusive")
EXIT_CODES = {"certified": 0, "not_certified": 1, "inconclusive": 4}
#: the law and condition every certificate is about (constants; the schema pins them)
LAW = {"name": "robust_ctc_corrected",
       "formula": "tau = M0(q)(ddq_d - kp e - kv de) + C0 dq + F0 + G0 - k sign(S), "
                  "S = gamma e + de, gamma = kp/kv",
       "condition": "k_i >= sup |rho_i| for every joint (componentwise)"}
INTEGRITY_COVERS = ("canonical JSON of the certificate without timestamp and integrity (a checksum "
                    "anyone can recompute, not a signature)")
#: the libraries a result depends on (versions recorded in the certificate; verify warns on a change)
LIBRARIES = ("python-flint", "sympy", "numpy", "casadi", "cvxpy", "clarabel", "rctc")


def library_versions() -> dict:
    """Installed versions of :data:`LIBRARIES` (``importlib.metadata``; None if not installed)."""
    out = {}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = __version__ if name == "rctc" else None
    return out


def _num(x, nd: int = 6) -> str:
    """A number for messages: ``15``, ``27.7515``, ``1e+300``."""
    if x is None:
        return "n/a"
    return f"{float(x):.{nd}g}"


def _nums(xs, nd: int = 6) -> str:
    """A list of numbers for messages: ``[15, 15]``."""
    return "[" + ", ".join(_num(x, nd) for x in xs) + "]"



# ----------------------------------------------------------------------------------------------
# JSON helpers: plain types, no non-finite numbers, no wall-clock timings (determinism)
# ----------------------------------------------------------------------------------------------
def _is_timing_key(k: str) -> bool:
    """Wall-clock measurements (they would make certificates non-deterministic)."""
    k = str(k).lower()
    if k in ("time_budget", "reaching_time"):
        return False
    return ("seconds" in k or "elapsed" in k or (k.startswith("time_") and k.endswith("_s"))
            or k.endswith(("_time", "_time_s", "_sec")) or k in ("time", "times", "timings"))


def _plain(x: Any, *, strip_timing: bool = True) -> Any:
    """JSON-ready copy: numpy -> Python, non-finite floats -> None, timing keys dropped."""
    if isinstance(x, dict):
        return {str(k): _plain(v, strip_timing=strip_timing) for k, v in x.items()
                if not (strip_timing and _is_timing_key(k))}
    if isinstance(x, (list, tuple)):
        return [_plain(v, strip_timing=strip_timing) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist(), strip_timing=strip_timing)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if x is None or isinstance(x, str):
        return x
    return str(x)


def _dumps(d: dict) -> str:
    """The file form of a certificate (:func:`rctc.jsonio.dumps`, UTF-8, one trailing newline)."""
    return jsonio.dumps(d, indent=1, ensure_ascii=False) + "\n"


def _digest(cert: dict) -> str:
    """``integrity.digest``: SHA-256 of the canonical JSON without ``timestamp`` and ``integrity``."""
    return jsonio.sha256_of({k: v for k, v in cert.items() if k not in ("timestamp", "integrity")})


def _atomic_write(path: Path, data: str | bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=str(path.parent), prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as f:
            f.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)   # mkstemp creates 0600; use the usual permissions
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise




# Certificate object
# ----------------------------------------------------------------------------------------------
@dataclass(eq=False)
class Certificate:
    """A robustness certificate (the JSON document as ``data``).

    Attributes
    ----------
    data : dict
        The certificate (see ``rctc/certificate/schema/certificate.schema.json``).
    """

    data: dict

    @property
    def verdict(self) -> str:
        return self.data["verdict"]

    @property
    def certified(self) -> bool:
        return self.verdict == "certified"

    @property
    def reasons(self) -> list[str]:
        return list(self.data["reasons"])

    @property
    def status(self) -> str:
        return self.verdict

    @property
    def message(self) -> str:
        return "; ".join(self.reasons) if self.reasons else "all steps passed; k_i >= k_i* on every joint"

    def to_dict(self) -> dict:
        return copy.deepcopy(self.data)

    def to_json(self) -> str:
        """Deterministic JSON (sorted keys, shortest round-trip floats); only ``timestamp`` varies."""
        return _dumps(self.data)

    def write(self, path: str | Path) -> Path:
        """Write the JSON atomically (temporary file + rename)."""
        p = Path(path)
        _atomic_write(p, self.to_json())
        return p

    @classmethod
    def from_dict(cls, d: dict) -> "Certificate":
        return cls(copy.deepcopy(d))

    def summary_lines(self) -> list[str]:
        """Console summary; hints only from proven facts (see :func:`_hint`)."""
        d = self.data
        name = d["config"].get("name", "config")
        lines = [f"rctc certify: {name}: {d['verdict'].upper().replace('_', ' ')}"]
        kr, kg = d.get("k_required"), d.get("k_given")
        lowers = [jb["lower"] for jb in d["rho"]["per_joint"]] if d.get("rho") else [None] * len(kg)
        for i, (a, b) in enumerate(zip(kg, kr or [None] * len(kg), strict=True)):
            lines.append(f"  joint {i + 1}: k_given = {_num(a)}, k_required = {_num(b)} "
                         f"(witnessed |rho_{i + 1}| >= {_num(lowers[i])})")
        for s in STEPS:
            st = d["steps"][s]
            lines.append(f"  {s}: {st['status']} - {st['message']}")
        for r in d["reasons"]:
            lines.append(f"  reason: {r}")
        hint = _hint(d)
        if hint:
            lines.append(f"  hint: {hint}")
        out = []
        for ln in lines:              # no line repeats the line above it
            if not out or out[-1] != ln:
                out.append(ln)
        return out


def _round_up(x: float) -> float:
    """``x`` rounded up to 4 significant digits (never below ``x``)."""
    if not x > 0:
        return 0.0
    scale = 10.0 ** (math.floor(math.log10(x)) - 3)
    y = math.ceil(x / scale * (1 + 1e-12)) * scale
    y = float(f"{y:.6g}")
    while y < x:                      # decimal rounding of the printed value must not go below x
        y = float(f"{y + scale:.6g}")
    return y


def _hint(d: dict) -> str | None:
    """A suggestion that follows from proven facts only.

    ``not_certified`` because some ``k_i`` is below the witnessed ``L_i`` (the condition provably
    fails): ``k_i >= U_i`` is certified sufficient on this tube (U is rigorous and the tube does
    not depend on k), so the hint suggests ``max(k_i, U_i rounded up)``.  ``inconclusive`` (the
    budget ran out with ``L_i <= k_i < U_i``): a 10x larger work budget, never a gain.
    """
    kr, kg = d.get("k_required") or [], d.get("k_given") or []
    if d["verdict"] == "inconclusive":
        wb = (d.get("config", {}).get("bound") or {}).get("work_budget", DEFAULT_WORK_BUDGET)
        return ("the bound's search stopped within its work budget with L_i <= k_i < U_i on some "
                f"joint (undecided, not a failure of the gains); try --set bound.work_budget={10 * int(wb)}")
    if d["verdict"] != "not_certified" or not d.get("rho") or len(kr) != len(kg) \
            or any(x is None for x in kr):
        return None
    lowers = [jb["lower"] for jb in d["rho"]["per_joint"]]
    if not any(a < lo for a, lo in zip(kg, lowers, strict=True)):
        return None
    # the hint is about the bound; a simulation failing at k < L is expected, not an obstacle
    others = [s for s in ("model_audit", "inertia") if d["steps"][s]["status"] != _PASS]
    if others:
        return None
    up = [max(float(a), _round_up(b)) for a, b in zip(kg, kr, strict=True)]
    return ("k_i >= U_i (the rigorous upper bound) is sufficient on this tube; try "
            f"--set 'gains.k={_nums(up, 12)}'")


def certificate_schema() -> dict:
    """The shipped JSON Schema (draft 2020-12) of certificates."""
    path = resources.files("rctc.certificate").joinpath("schema", "certificate.schema.json")
    return json.loads(path.read_text("utf-8"))


def _dotted(path) -> str:
    """``("rho", "per_joint", 0, "upper")`` -> ``rho.per_joint[0].upper``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "<root>"


def validate_schema(cert: dict) -> list[str]:
    """Schema violations of a certificate dict (empty list: valid); each names the field
    (``rho.per_joint[0].upper: ...``)."""
    v = jsonschema.Draft202012Validator(certificate_schema())
    errs = sorted(v.iter_errors(cert), key=lambda e: [str(x) for x in e.absolute_path])
    out = []
    for e in errs:
        msg = e.message if len(e.message) <= 200 else e.message[:200] + "..."
        out.append(f"{_dotted(e.absolute_path)}: {msg}")
    return out


# ----------------------------------------------------------------------------------------------


def _timestamp() -> str:
    """UTC now, or ``SOURCE_DATE_EPOCH`` if set (reproducible builds: then nothing varies)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch and epoch.strip().isdigit():
        when = _dt.datetime.fromtimestamp(int(epoch), _dt.timezone.utc)
    else:
        when = _dt.datetime.now(_dt.timezone.utc)
    return when.replace(microsecond=0).isoformat()


def load_certificate(path: str | Path) -> dict:
    """Read a certificate JSON (bad file -> InputError naming it)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("certificate", "an existing certificate JSON file", str(p)) from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError("certificate", "a readable UTF-8 JSON file", f"{p} ({err})") from None
    def _no_constants(name):
        raise ValueError(f"non-finite number {name} (a certificate holds finite numbers only)")

    try:
        d = json.loads(text, parse_constant=_no_constants)
    except ValueError as err:   # JSONDecodeError is a ValueError
        raise InputError("certificate", "valid JSON", str(p), f"JSON error: {err}") from None
    if not isinstance(d, dict):
        raise InputError("certificate", "a JSON object", type(d).__name__)
    return d

