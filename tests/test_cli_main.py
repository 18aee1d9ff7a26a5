import os
import subprocess
import sys

import pytest

from keyclone.cli.main import main


def test_help_exits_zero(capsys):
    try:
        main(["--help"])
    except SystemExit as e:
        assert e.code == 0
    out = capsys.readouterr().out
    assert "keyclone" in out and "demo" in out


def test_no_command_prints_help_and_returns_2(capsys):
    assert main([]) == 2


def test_an_interrupt_exits_130_and_says_so(monkeypatch, capsys):
    import keyclone.cli.keyposes as kp

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(kp, "cmd_keyposes", interrupted)
    assert main(["keyposes", "demo:I"]) == 130
    assert capsys.readouterr().err.strip() == "keyclone: interrupted"


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (Linux) to play a full disk")
@pytest.mark.parametrize("argv", [["keyposes", "demo:I", "--json"], ["keyposes", "demo:I"]])
def test_a_full_disk_under_stdout_is_one_line_and_exit_2(argv):
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "keyclone", *argv], stdout=full, stderr=subprocess.PIPE, text=True)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        "keyclone: error: cannot write (No space left on device): free space or choose another output"
    ]
