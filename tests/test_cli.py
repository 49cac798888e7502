"""The console-script dispatcher: usage, unknown commands, and the hint for a missing extra."""

import sys

import pytest

from pivot_gym import cli


def test_usage_lists_every_command(capsys):
    assert cli.main([]) == 0
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in out


def test_unknown_command_is_an_error_naming_it(capsys):
    assert cli.main(["reproduse"]) == 2
    assert "reproduse" in capsys.readouterr().err


def test_missing_extra_gives_a_one_line_hint(monkeypatch, capsys):
    # Simulate an install without stable-baselines3: importing it fails inside the subcommand.
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    monkeypatch.delitem(sys.modules, "pivot_gym.agents.train", raising=False)
    monkeypatch.delitem(sys.modules, "pivot_gym.agents.config", raising=False)
    code = cli.main(["train", "--algo", "ppo", "--timesteps", "1"])
    err = capsys.readouterr().err
    assert code == 1
    assert "'rl' extra" in err and "pip install" in err


def test_version(capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("pivot-gym ")


@pytest.mark.parametrize("command", ["reproduce", "train", "benchmark", "sweep"])
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    assert "usage" in capsys.readouterr().out
