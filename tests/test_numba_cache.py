"""keyclone finds numba a writable cache folder on a read-only install with no writable home."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import keyclone


def test_an_explicit_numba_cache_dir_is_kept(monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/somewhere/chosen")
    monkeypatch.setattr(keyclone, "_writable", lambda path: False)
    keyclone._ensure_numba_cache()
    assert os.environ["NUMBA_CACHE_DIR"] == "/somewhere/chosen"


def test_a_writable_install_or_user_cache_needs_nothing(monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    seen = []
    monkeypatch.setattr(keyclone, "_writable", lambda path: seen.append(path) or len(seen) == 2)
    keyclone._ensure_numba_cache()
    assert "NUMBA_CACHE_DIR" not in os.environ
    assert seen[0].endswith(os.path.join("keyclone", "__pycache__")) and seen[1].endswith(
        os.path.join(".cache", "numba")
    )


def test_neither_writable_sends_the_cache_to_a_per_user_temp_folder(monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(keyclone, "_writable", lambda path: False)
    keyclone._ensure_numba_cache()
    assert os.environ["NUMBA_CACHE_DIR"] == os.path.join(tempfile.gettempdir(), f"keyclone-numba-{os.getuid()}")


def test_writable_is_false_for_a_path_under_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    assert keyclone._writable(str(tmp_path / "sub")) and not keyclone._writable(str(f / "sub"))


def test_a_compiled_kernel_runs_with_its_cache_in_the_chosen_folder(tmp_path):
    """End to end in a child: the chosen folder receives numba's cache files and the kernel gives its answer."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "nb"))
    code = (
        "import numpy as np; from keyclone.codebook import Codebook; cb = Codebook(tolerance_deg=16.0);"
        "print(cb.assign_many(np.array([[2048]*6, [2049]*6, [2600]*6])).tolist())"
    )
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[0, 0, 1]"
    assert any(p.suffix in (".nbi", ".nbc") for p in (tmp_path / "nb").rglob("*"))
