"""Command-line front end: ``rctc certify | verify | report | bound | lmi | audit | reproduce``.

No mathematics here: each subcommand dispatches to ``add_<cmd>_arguments(parser)`` and
``run_<cmd>(args) -> int`` of the module that implements it.

Exit codes (every command): 0 certified / valid, 1 not certified (the condition provably fails) /
invalid, 2 bad input (every problem listed on stderr, one per line, no traceback, nothing
written), 3 numerical failure (a computation broke, a non-finite number, the outer time limit),
4 inconclusive (the deterministic work budget ran out with ``L_i <= k_i < U_i``: raise
``bound.work_budget``).
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from rctc import __version__
from rctc.errors import ConfigError, InputError, NumericalError

#: exit codes of every command
EXIT_OK, EXIT_FAIL, EXIT_INPUT, EXIT_NUMERICAL, EXIT_INCONCLUSIVE = 0, 1, 2, 3, 4

_COMMANDS = {
    "certify": ("rctc.certificate.pipeline", "certify gains for a configuration (default: the paper's setup)"),
    "verify": ("rctc.certificate.pipeline", "independently re-check a certificate JSON"),
    "report": ("rctc.certificate.pipeline", "render HTML and Markdown reports from a certificate"),
    "bound": ("rctc.bound.engine", "rigorous bound on the mismatch rho and the minimal gain k"),
    "lmi": ("rctc.lmi.core", "certified inertia bounds, decay/reaching time, plain-CTC linear analysis"),
    "audit": ("rctc.audit.proof", "symbolic audit of the paper's Lyapunov proof"),
    "reproduce": ("rctc.papers.ahmed_robust_ctc.reproduce", "reproduce the paper's Tables 1-2 and Figures 1-2"),
}


def _one_line(text: str) -> str:
    return " ".join(text.split()) if "\n" in text else text


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors are bad input: exit 2, one line
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rctc", description="Verify robust computed-torque control.")
    parser.add_argument("--version", action="version", version=f"rctc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (modname, helptext) in _COMMANDS.items():
        p = sub.add_parser(name, help=helptext, description=helptext)
        mod = importlib.import_module(modname)   # a broken import is a bug: let it surface
        getattr(mod, f"add_{name}_arguments")(p)
        p.set_defaults(_run=getattr(mod, f"run_{name}"))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args))
    except ConfigError as exc:
        for prob in exc.problems:      # every problem, one line each
            print(f"rctc {args.command}: error: {_one_line(str(prob))}", file=sys.stderr)
        return 2
    except InputError as exc:
        print(f"rctc {args.command}: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except NumericalError as exc:
        msg = _one_line(str(exc))
        msg = msg[len("numerical failure:"):].lstrip() if msg.startswith("numerical failure:") else msg
        print(f"rctc {args.command}: numerical failure: {msg}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"rctc {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `rctc audit | head`: the reader went away, not an error of ours
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
