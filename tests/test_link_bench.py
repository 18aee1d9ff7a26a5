"""`keyclone bench link` runs end to end at a small size (figures are not asserted: no timed asserts)."""

from __future__ import annotations

import json

from keyclone.cli.main import main


def test_bench_link_small(tmp_path, capsys):
    out = tmp_path / "link.json"
    rc = main(
        [
            "bench",
            "link",
            "--datagrams",
            "3000",
            "--latency-packets",
            "100",
            "--loss-frames",
            "60",
            "--no-filter",
            "--out",
            str(out),
        ]
    )
    res = json.loads(out.read_text())
    assert res["fuzz"]["ok"] and res["fuzz"]["out_of_limit_commands"] == 0
    assert res["fuzz"]["accepted"] == res["fuzz"]["genuine"] > 0
    assert res["auth"]["ok"] and res["auth"]["accepted"] == res["auth"]["genuine"]
    assert res["loss"]["ok"] and all(r["final_error_counts"] <= 1 for r in res["loss"]["runs"])
    assert res["latency"]["logged"] == 100 and res["latency"]["latency_ms"]["median"] > 0
    assert rc in (0, 1)  # 1 only when a timing goal was missed on a loaded machine
    assert json.loads(capsys.readouterr().out)["fuzz"]["datagrams"] == 3000
