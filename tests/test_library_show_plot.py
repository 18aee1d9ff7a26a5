"""``keyclone library --db X show ID --plot PNG [--input FILE]``: the stored action as a replay commands it."""

import json

from keyclone.cli.main import main


def _store(tmp_path, capsys):
    db = tmp_path / "lib.db"
    assert main(["library", "--db", str(db), "add", "demo:I", "--frames", "0:120", "--json"]) == 0
    return db, json.loads(capsys.readouterr().out.splitlines()[-1])


def test_show_plot_draws_the_action_and_its_error_against_the_recording(tmp_path, capsys):
    db, added = _store(tmp_path, capsys)
    png = tmp_path / "a.png"
    assert (
        main(["library", "--db", str(db), "show", "1", "--plot", str(png), "--input", "demo:I", "--frames", "0:120"])
        == 0
    )
    out = capsys.readouterr().out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    err = float(out.split("eq.-4 error against demo:I: ")[1].split(" deg")[0])
    assert err == round(added["error_deg"], 3)  # the same figure add reported when it stored the action
    # against another stretch of the recording the error is larger: the check means something
    assert (
        main(["library", "--db", str(db), "show", "1", "--plot", str(png), "--input", "demo:I", "--frames", "120:240"])
        == 0
    )
    other = float(capsys.readouterr().out.split("eq.-4 error against demo:I: ")[1].split(" deg")[0])
    assert other > 2 * err
    assert main(["library", "--db", str(db), "show", "1", "--plot", str(tmp_path / "b.png")]) == 0
    assert "eq.-4" not in capsys.readouterr().out and (tmp_path / "b.png").exists()


def test_show_plot_refuses_what_it_cannot_do(tmp_path, capsys):
    db, _ = _store(tmp_path, capsys)
    assert main(["library", "--db", str(db), "show", "1", "--input", "demo:I"]) == 2
    assert "go with --plot" in capsys.readouterr().err
    assert main(["library", "--db", str(db), "show", "1", "--plot", str(tmp_path / "no" / "x.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert (
        main(
            [
                "library",
                "--db",
                str(db),
                "show",
                "1",
                "--plot",
                str(tmp_path / "x.png"),
                "--input",
                str(tmp_path / "missing.txt"),
            ]
        )
        == 2
    )
    assert not (tmp_path / "x.png").exists()
