"""Command-line front end: ``rctc certify | verify | report | bound | lmi | audit | reproduce |
sweep | validate``.

No mathematics here and none in the command modules: each subcommand is a module
``rctc.cli.<command>`` with ``add_arguments(parser)`` and ``run(args) -> int`` that parses, calls
the computation (which knows nothing of argparse) and prints / writes the results.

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
from rctc.cli._common import EXIT_INPUT, EXIT_NUMERICAL
from rctc.errors import ConfigError, InputError, NumericalError

#: subcommand -> one-line help; the implementation is the module ``rctc.cli.<subcommand>``
_COMMANDS = {
    "certify": "certify gains for a configuration (default: the paper's setup)",
    "verify": "independently re-check a certificate JSON",
    "report": "render HTML and Markdown reports from a certificate",
    "bound": "rigorous bound on the mismatch rho and the minimal gain k",
    "lmi": "certified inertia bounds, decay/reaching time, plain-CTC linear analysis",
    "audit": "symbolic audit of the paper's Lyapunov proof",
    "reproduce": "reproduce the paper's Tables 1-2 and Figures 1-2",
    "synthesize": "certified boundary-layer gains for a tracking-error bound within torque limits",
    "sweep": "certify a grid / random sample of config overrides (joblib or Dask; resumable)",
    "validate": "Monte-Carlo evidence for a config: sharded closed-loop runs (never a certificate)",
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
    for name, helptext in _COMMANDS.items():
        p = sub.add_parser(name, help=helptext, description=helptext)
        mod = importlib.import_module(f"rctc.cli.{name}")   # a broken import is a bug: let it surface
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_INPUT
    try:
        return int(args._run(args))
    except ConfigError as exc:
        for prob in exc.problems:      # every problem, one line each
            print(f"rctc {args.command}: error: {_one_line(str(prob))}", file=sys.stderr)
        return EXIT_INPUT
    except InputError as exc:
        print(f"rctc {args.command}: error: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_INPUT
    except NumericalError as exc:
        msg = _one_line(str(exc))
        msg = msg[len("numerical failure:"):].lstrip() if msg.startswith("numerical failure:") else msg
        print(f"rctc {args.command}: numerical failure: {msg}", file=sys.stderr)
        return EXIT_NUMERICAL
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
