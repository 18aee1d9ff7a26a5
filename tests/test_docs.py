"""The docs the README promises exist, and docs/benchmarks.md holds every section."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_benchmarks_md_is_collected_from_the_sections():
    r = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "collect_benchmarks.py"), "--check"], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr


def test_readme_links_resolve_and_quick_start_has_the_two_commands():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert "make demo" in text and "make test" in text
    for link in re.findall(r"\]\(((?:docs)/[^)#]+)\)", text):
        assert (REPO / link).exists(), link
