"""The console command: every subcommand is wired and has --help."""

from __future__ import annotations

import subprocess
import sys

import pytest

from omnideep.cli import COMMANDS, main


def test_top_level_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name, _ in COMMANDS:
        assert name in out


@pytest.mark.parametrize("name", [name for name, _ in COMMANDS])
def test_each_subcommand_has_help(name, capsys):
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    assert "usage: omnideep " + name in capsys.readouterr().out


def test_python_dash_m_runs_the_same_command():
    res = subprocess.run([sys.executable, "-m", "omnideep", "--help"], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    assert "calibrate" in res.stdout


def test_unknown_subcommand_is_an_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err
