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
    assert ns["cert"].verdict in ("certified", "not_certified")
    assert ns["ddq"].shape == (1000, 2)
