"""CLI of the link: keygen, and bad input to stream/robot -> exit 2 with one line, no traceback."""

from __future__ import annotations

import errno
import os
import socket
import stat
import threading

import pytest

from keyclone.cli.main import main
from keyclone.errors import InputError
from keyclone.link.packet import read_key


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


def test_keygen_to_a_full_disk_says_so_in_one_line_and_leaves_no_partial_key(tmp_path, key, capsys, monkeypatch):
    capsys.readouterr()
    assert main(["keygen", "--force", "/dev/full"]) == 2  # a device, not a key file: refused before writing
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "not a regular file" in err
    old = key.read_text()

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)  # the disk fills while the new key is written
    assert main(["keygen", "--force", str(key)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "No space left on device" in err and "nothing was changed" in err
    assert key.read_text() == old and sorted(p.name for p in tmp_path.iterdir()) == ["k.key"]


def test_keygen_never_writes_through_a_symlink_or_into_a_fifo(tmp_path, capsys):
    target = tmp_path / "elsewhere.txt"
    target.write_text("precious\n")
    link = tmp_path / "link.key"
    link.symlink_to(target)
    assert main(["keygen", "--force", str(link)]) == 2
    assert target.read_text() == "precious\n" and link.is_symlink()
    fifo = tmp_path / "fifo.key"
    os.mkfifo(fifo)
    rc = []
    t = threading.Thread(target=lambda: rc.append(main(["keygen", "--force", str(fifo)])), daemon=True)
    t.start()
    t.join(10)
    assert rc == [2]  # refused at once; writing into it would wait for a reader for ever
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("not a regular file" in x for x in err)


@pytest.mark.parametrize("hex_key", ["00" * 32, "ff" * 16, "0102" * 16])
def test_a_key_without_entropy_is_refused(tmp_path, capsys, hex_key):
    p = tmp_path / "weak.key"
    p.write_text(hex_key + "\n")
    p.chmod(0o600)
    with pytest.raises(InputError, match="distinct byte values"):
        read_key(p)
    capsys.readouterr()
    assert main(["stream", "--demo", "I", "--to", "127.0.0.1:9", "--key", str(p)]) == 2
    assert "not a random key" in capsys.readouterr().err
