"""Ahmed, Mary, Jasim, *Robust Computed Torque Control for Uncertain Robotic Manipulators*:
the transcription of the printed model eq. (37) (:mod:`.eq37`), the equation-by-equation audit of
the Lyapunov proof (:mod:`.findings`, :func:`.findings.audit_proof`), and the reproduction of
Tables 1-2 / Figures 1-2 (:mod:`.reproduce`).

Nothing is imported here: the paper's setup ``paper.toml`` is loaded by :mod:`rctc.problem`, which
the audit and the reproduction themselves import (importing them here would be a cycle).
"""
