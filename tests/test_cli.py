"""The command-line layer (rctc/cli/): one module per command, --help / --version, exit codes,
JSON output through rctc.jsonio, and no CLI glue left in the compute modules."""
from __future__ import annotations

import ast
import importlib
import json
from pathlib import Path

import pytest

from rctc import __version__
from rctc.cli import _COMMANDS, build_parser, main
from rctc.cli._common import VERDICT_EXIT, emit, write_file
from rctc.errors import InputError

ROOT = Path(__file__).resolve().parents[1] / "rctc"


@pytest.mark.parametrize("command", sorted(_COMMANDS))
def test_every_command_is_a_module_with_add_arguments_and_run(command):
    mod = importlib.import_module(f"rctc.cli.{command}")
    assert callable(mod.add_arguments) and callable(mod.run)
    assert mod.__doc__ and f"rctc {command}" in mod.__doc__


@pytest.mark.parametrize("command", sorted(_COMMANDS))
def test_help_of_every_command(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: rctc {command}")


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"rctc {__version__}"


def test_no_command_and_unknown_command_are_bad_input(capsys):
    assert main([]) == 2
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_verdict_exit_codes():
    assert VERDICT_EXIT == {"certified": 0, "not_certified": 1, "inconclusive": 4}


def test_bad_option_values_are_exit_2_naming_the_field(capsys):
    assert main(["lmi", "--work-budget", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--work-budget" in err
    assert main(["bound", "--time-budget", "3"]) == 2
    assert "--work-budget" in capsys.readouterr().err     # the replacement is named
    assert main(["reproduce", "--dt", "-1"]) == 2
    assert "--dt" in capsys.readouterr().err


def test_emit_and_write_file(tmp_path, capsys):
    emit("--json", "-", '{"a": 1}')
    assert capsys.readouterr().out == '{"a": 1}\n'
    target = tmp_path / "sub" / "x.json"
    emit("--json", str(target), '{"b": 2}')
    assert json.loads(target.read_text()) == {"b": 2}
    assert [p.name for p in target.parent.iterdir()] == ["x.json"]      # no temporary file left
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(InputError, match="--json"):
        write_file("--json", str(blocker / "x.json"), "{}")


def test_unwritable_json_path_is_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["audit", "--n", "2", "--json", str(blocker / "a.json")]) == 2
    assert "--json" in capsys.readouterr().err


def test_compute_modules_define_no_cli_glue():
    """After the move, only rctc/cli/ parses arguments: no add_*_arguments / run_* elsewhere, and
    argparse is imported only there."""
    bad = []
    for path in ROOT.rglob("*.py"):
        if path.parent.name == "cli":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef) and (
                    (node.name.startswith("add_") and node.name.endswith("_arguments"))
                    or (node.name.startswith("run_") and node.name[4:] in _COMMANDS)):
                bad.append(f"{path.relative_to(ROOT)}: def {node.name}")
            if isinstance(node, ast.Import) and any(a.name == "argparse" for a in node.names):
                bad.append(f"{path.relative_to(ROOT)}: import argparse")
    assert bad == []


def test_parser_builds_every_subcommand():
    parser = build_parser()
    for command in _COMMANDS:
        args = parser.parse_args([command] + (["x.json"] if command == "verify" else [])
                                 + (["x.json", "--out", "d"] if command == "report" else []))
        assert args.command == command and callable(args._run)


def test_lmi_json_to_stdout_is_pure_json(capsys):
    """``rctc lmi --json -``: the JSON owns stdout (the summary goes to stderr); omega_n = sqrt(kp)
    and zeta = kv / (2 sqrt(kp)) of the paper's kp = 5, kv = 3, numbers formatted like [15, 15]."""
    assert main(["lmi", "--work-budget", "2000", "--json", "-"]) == 1     # k = 15 provably fails
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert d["nominal_linear"]["natural_frequency"] == pytest.approx([5 ** 0.5] * 2, rel=1e-15)
    assert d["nominal_linear"]["damping"] == pytest.approx([3 / (2 * 5 ** 0.5)] * 2, rel=1e-15)
    assert "omega_n = sqrt(kp) = 2.236 rad/s" in err and "k = [15, 15]" in err
    lines = err.splitlines()
    # no line repeats the one above
    assert all(a != b for a, b in zip(lines, lines[1:], strict=False))
    assert "not_certified: not certified" not in err
