"""``python -m keyclone`` runs the command line the ``keyclone`` script runs."""

import subprocess
import sys


def test_python_dash_m_keyclone_is_the_command_line():
    r = subprocess.run(
        [sys.executable, "-m", "keyclone", "library", "--help"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and "usage: keyclone library" in r.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "keyclone", "no-such-command"], capture_output=True, text=True, timeout=120
    )
    assert bad.returncode == 2 and "invalid choice" in bad.stderr
