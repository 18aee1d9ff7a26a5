"""Shared fixtures. Tests that read ../shared/data skip with a reason when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
MSR_DIR = Path(os.environ.get("KEYCLONE_MSR_DIR", REPO.parent / "shared" / "data" / "msr-action3d"))


@pytest.fixture(scope="session")
def msr_dir() -> Path:
    if not MSR_DIR.is_dir() or not any(MSR_DIR.glob("*_skeleton3D.txt")):
        pytest.skip(f"MSR Action3D recordings not found at {MSR_DIR} (set KEYCLONE_MSR_DIR or place ../shared)")
    return MSR_DIR


@pytest.fixture(scope="session")
def msr_files(msr_dir: Path) -> list[Path]:
    return sorted(msr_dir.glob("*_skeleton3D.txt"))


@pytest.fixture
def close_senders(monkeypatch):
    """Close every link PacketSender the test made (no ResourceWarning for open sockets)."""
    from keyclone.link.sender import PacketSender

    made = []
    orig = PacketSender.__init__

    def init(self, *a, **kw):
        orig(self, *a, **kw)
        made.append(self)

    monkeypatch.setattr(PacketSender, "__init__", init)
    yield
    for tx in made:
        tx.close()
