"""The README's Python API tour runs as written (keeps the README true)."""
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_python_tour_runs():
    text = README.read_text()
    start = text.index("```python\nimport numpy as np") + len("```python\n")
    code = text[start:text.index("```", start)]
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    # the paper's k = 15 is far below the certified k* (reports/paper-certificate.md)
    assert ns["b"].k_required[0] > 400 and ns["problem"].gains.k == 15.0
    assert ns["v"].status == "passed"
    # the README's own robot: k = [40, 15] against certified sup|rho_i| <= U = [12.70, 2.052]
    # (witnessed >= [12.66, 2.045]): k_i > 3 U_i on both joints, so the verdict must be
    # "certified" (exit 0), and the certificate records those bounds
    cert = ns["cert"]
    assert cert.verdict == "certified" and cert.certified
    U = cert.data["k_required"]
    assert 12.6 < U[0] < 12.8 and 2.0 < U[1] < 2.1, U
    assert all(k >= 3.0 * u for k, u in zip([40.0, 15.0], U, strict=True))
    assert cert.data["reasons"] == []
    assert ns["ddq"].shape == (1000, 2)
