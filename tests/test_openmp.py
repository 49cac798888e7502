"""Every pivot-gym command runs with idle OpenMP threads asleep (pivot_gym.openmp), unless the user chose."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pivot_gym.openmp import WAIT_POLICY, sleep_idle_openmp_threads


def test_the_policy_is_set_only_where_the_user_set_none():
    environ: dict[str, str] = {}
    assert sleep_idle_openmp_threads(environ) and environ == {"OMP_WAIT_POLICY": WAIT_POLICY}
    mine = {"OMP_WAIT_POLICY": "ACTIVE"}
    assert not sleep_idle_openmp_threads(mine) and mine == {"OMP_WAIT_POLICY": "ACTIVE"}


@pytest.mark.parametrize(("preset", "expected"), [(None, "PASSIVE"), ("ACTIVE", "ACTIVE")])
def test_the_console_script_sets_it_before_the_command_loads(preset, expected):
    """In a fresh process, as `pivot-gym reproduce --help` runs: the variable is set when the command's module
    is imported (before it can load numba's parallel layer or torch), and a user's value is kept."""
    code = (
        "import os, sys\n"
        "from pivot_gym import cli\n"
        "seen = {}\n"
        "class Probe:\n"
        "    def main(self, argv):\n"
        "        seen['policy'] = os.environ.get('OMP_WAIT_POLICY')\n"
        "        return 0\n"
        "sys.modules['probe_command'] = Probe()\n"
        "cli.COMMANDS['probe'] = cli.Command('probe_command', (), 'a probe')\n"
        "assert cli.main(['probe']) == 0\n"
        "print(seen['policy'])\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if preset is not None:
        env["OMP_WAIT_POLICY"] = preset
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == expected
