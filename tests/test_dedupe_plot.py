"""``keyclone bench dedupe --plot``: every threshold's figures (``pr_curve``) and their precision-recall PNG."""

import json

import pytest

from keyclone.bench import dedupe as ev
from keyclone.bench.dedupe import plot_dedupe_curves
from keyclone.cli.main import main

QUIET = dict(log=lambda *a: None)


def _manifest(tmp_path, subjects=(1, 2)):
    rows = []
    for s in subjects:
        rows += [
            f"demo:I:{s}1,{s},I,,0:110,",
            f"demo:II:{s}1,{s},II,,0:110,",
            f"demo:I:{s}2,{s},I,,0:110,",
            f"demo:IV:{s}1,{s},IV,,0:110,",
        ]
    p = tmp_path / "m.csv"
    p.write_text("\n".join(["path,subject,action,execution,frames,format", *rows]) + "\n")
    return p


def test_pr_curve_holds_every_threshold_and_agrees_with_the_other_fields(tmp_path):
    items = ev.load_manifest(_manifest(tmp_path), **QUIET)
    r = ev.dedupe_figures(items, ev.KEYCLONE, {}, train=(1,), **QUIET)
    pc = {c["threshold"]: c for c in r["pr_curve"]}
    assert sorted(pc) == [float(t) for t in ev.THRESHOLDS]
    tuned = pc[r["threshold_tuned_on_s01_s03"]]
    assert tuned["train"] == r["train_s01_s03"] and tuned["held_out"] == r["held_out_all"]
    shipped = pc[round(r["at_shipped_threshold"]["threshold"], 2)]
    assert shipped["all"] == r["at_shipped_threshold"]["all"]


def test_the_plot_has_one_panel_per_group_and_refuses_nothing_to_plot(tmp_path):
    items = ev.load_manifest(_manifest(tmp_path), **QUIET)
    untuned = [ev.dedupe_figures(items, m, {}, train=(), **QUIET) for m in (ev.KEYCLONE, ev.ARM_POSITIONS)]
    # nobody trained: everyone is held out, one panel
    assert all("train" not in c and c["held_out"] == c["all"] for m in untuned for c in m["pr_curve"])
    out = plot_dedupe_curves(untuned, tmp_path / "sub" / "one.png")
    tuned = [ev.dedupe_figures(items, ev.KEYCLONE, {}, train=(1,), **QUIET)]
    two = plot_dedupe_curves(tuned, tmp_path / "two.png")
    from PIL import Image

    w1, h1 = Image.open(out).size
    w2, h2 = Image.open(two).size
    assert h1 == pytest.approx(h2, abs=30) and w2 > 1.6 * w1  # two panels side by side
    with pytest.raises(ValueError, match="no methods"):
        plot_dedupe_curves([], tmp_path / "none.png")


def test_cli_plot_writes_the_png_and_refuses_what_has_no_duplicate_figures(tmp_path, capsys):
    m = _manifest(tmp_path, subjects=(1,))
    png = tmp_path / "pr.png"
    assert (
        main(
            [
                "bench",
                "dedupe",
                "--manifest",
                str(m),
                "--train-subjects",
                "none",
                "--what",
                "dedupe",
                "--plot",
                str(png),
                "--json",
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [len(d["pr_curve"]) for d in res["dedupe"]] == [len(ev.THRESHOLDS)] * len(res["dedupe"])
    assert main(["bench", "dedupe", "--manifest", str(m), "--what", "storage", "--plot", str(png)]) == 2
    assert "--what dedupe" in capsys.readouterr().err
    assert (
        main(["bench", "dedupe", "--manifest", str(m), "--what", "dedupe", "--plot", str(tmp_path / "no" / "x.png")])
        == 2
    )
    assert "does not exist" in capsys.readouterr().err


def test_text_mode_ends_with_a_table_of_every_method(tmp_path, capsys):
    m = _manifest(tmp_path)
    assert main(["bench", "dedupe", "--manifest", str(m), "--train-subjects", "1", "--what", "dedupe"]) == 0
    out = capsys.readouterr().out.splitlines()
    k = next(i for i, x in enumerate(out) if x.startswith("duplicate skips, precision / recall / F1"))
    head, rows = out[k + 1], out[k + 3 :]
    assert head.split()[:3] == ["method", "tuned", "at"] and "leave-one-out" in head
    names = [r.split("  ")[0].strip() for r in rows]
    assert names[:3] == ["keyclone, default", "paper", "keyclone on the robot's input"] and len(rows) == 4
    assert rows[-1].startswith("reference: the person's 3D arm positions")
    assert all(r.count(" / ") == 2 * 4 for r in rows)  # training, held out, leave-one-out, everyone
