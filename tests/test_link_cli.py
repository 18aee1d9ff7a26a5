"""CLI of the link: keygen, and bad input to stream/robot -> exit 2 with one line, no traceback."""

from __future__ import annotations

import socket
import stat

import pytest

from keyclone.cli.main import main


@pytest.fixture()
def key(tmp_path):
    p = tmp_path / "k.key"
    assert main(["keygen", str(p)]) == 0
    return p


def test_keygen_writes_0600_and_refuses_to_overwrite(key, capsys):
    assert stat.S_IMODE(key.stat().st_mode) == 0o600
    capsys.readouterr()
    assert main(["keygen", str(key)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["keygen", str(key), "--force"]) == 0


@pytest.mark.parametrize(
    "argv, words",
    [
        (["stream", "--to", "127.0.0.1:9"], "exactly one"),
        (["stream", "a.txt", "--demo", "I", "--to", "127.0.0.1:9"], "exactly one"),
        (["stream", "--demo", "I", "--to", "nowhere"], "HOST:PORT"),
        (["stream", "--demo", "I", "--to", "127.0.0.1:9", "--algorithm", "nope"], "--algorithm"),
        (["stream", "--source", "bogus:1", "--to", "127.0.0.1:9"], ""),
        (["stream", "missing-file.txt", "--to", "127.0.0.1:9"], "missing-file.txt"),
        (["robot", "--listen", "127.0.0.1:x"], "port"),
        (["robot", "--backend", "warp-drive", "--listen", "127.0.0.1:0"], "mock, sim, dynamixel"),
        (["robot", "--backend-option", "novalue", "--listen", "127.0.0.1:0"], "KEY=VALUE"),
        (["robot", "--max-actions", "0", "--listen", "127.0.0.1:0"], "--max-actions must be >= 1, got 0"),
        (
            ["robot", "--log-commands", "/nonexistent-dir/x.jsonl", "--listen", "127.0.0.1:0"],
            "folder /nonexistent-dir does not exist: create it first",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(key, capsys, argv, words):
    assert main(argv + ["--key", str(key)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("keyclone: error: ") and words in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_missing_key_file_and_busy_port(tmp_path, key, capsys):
    assert main(["robot", "--key", str(tmp_path / "none.key")]) == 2
    assert "keygen" in capsys.readouterr().err
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        assert main(["robot", "--key", str(key), "--listen", f"127.0.0.1:{s.getsockname()[1]}"]) == 2
        assert "--listen" in capsys.readouterr().err
    finally:
        s.close()
