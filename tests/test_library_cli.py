"""``keyclone library ...`` end to end through main()."""

import json

import pytest

from keyclone.cli.main import main


@pytest.fixture
def two_files(msr_files):
    pick = [p for p in msr_files if p.name.startswith(("a01_s01_e01", "a01_s01_e02", "a05_s01_e01"))]
    assert len(pick) == 3
    return pick


@pytest.mark.shared_data
def test_add_list_show_export_stats(tmp_path, capsys, two_files):
    db = str(tmp_path / "l.db")
    rc = main(["library", "--db", db, "add", *map(str, two_files), str(tmp_path / "missing.txt"), "--json"])
    out = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert rc == 2  # one input was rejected
    assert [o["input"] for o in out] == [*map(str, two_files), str(tmp_path / "missing.txt")]
    assert out[0]["decision"] == "stored" and out[0]["action_id"] == 1
    assert out[-1]["decision"] == "rejected" and "missing" in out[-1]["reason"]
    for o in out:
        assert set(o) >= {"input", "decision", "action_id", "matched_id", "similarity", "keyposes", "bytes"}
    assert main(["library", "--db", db, "stats", "--json"]) == 0
    st = json.loads(capsys.readouterr().out)
    assert st["actions"] == sum(o["decision"] == "stored" for o in out)
    assert set(st) >= {"actions", "groups", "bytes_per_action", "bytes_per_frame", "db_bytes"}
    assert main(["library", "--db", db, "export", "1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["id"] == 1 and all(len(k["counts"]) == 6 for k in doc["keyposes"]) and doc["keyposes"][0]["t_s"] == 0
    assert main(["library", "--db", db, "export", "1", "--csv"]) == 0
    csv = capsys.readouterr().out.splitlines()
    assert csv[0].startswith("t_s,interval_ms,group,l_elbow") and len(csv) == len(doc["keyposes"]) + 1
    assert main(["library", "--db", db, "rename", "1", "wave"]) == 0
    assert main(["library", "--db", db, "list", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[0])["name"] == "wave"
    assert main(["library", "--db", db, "show", "99"]) == 2
    assert "no action 99" in capsys.readouterr().err
    (tmp_path / "x.json").write_text(json.dumps(doc))
    assert main(["library", "--db", str(tmp_path / "m.db"), "import", str(tmp_path / "x.json"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["decision"] == "stored"
    assert main(["library", "--db", db, "delete", "1"]) == 0


def test_force_and_duplicate_via_cli(tmp_path, capsys):
    db = str(tmp_path / "d.db")
    args = ["library", "--db", db, "add", "demo:I", "demo:I", "--json"]
    rc = main(args)
    out = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    if out[0]["decision"] == "rejected":
        pytest.skip("the built-in demonstrator is not available: " + out[0].get("reason", ""))
    assert (
        rc == 0 and out[0]["decision"] == "stored" and out[1]["decision"] == "duplicate" and out[1]["matched_id"] == 1
    )
    main(["library", "--db", db, "add", "demo:I", "--force", "--json"])
    assert json.loads(capsys.readouterr().out)["decision"] == "stored"


def test_not_a_library_is_a_clear_error(tmp_path, capsys):
    p = tmp_path / "bad.db"
    p.write_text("nope" * 100)
    assert main(["library", "--db", str(p), "stats"]) == 2
    assert "not a keyclone library" in capsys.readouterr().err


def test_bench_library_small(capsys):
    assert main(["bench", "library", "--actions", "3000", "--queries", "20", "--check", "10", "--json"]) == 0
    cap = capsys.readouterr()
    r = json.loads(cap.out)  # stdout is exactly the JSON; the stages are reported on stderr
    assert r["actions"] == 3000 and r["exactness_mismatches"] == 0
    assert "bench library: building a synthetic library of 3,000 actions" in cap.err and "20 queries" in cap.err
    assert 0 < r["record_decode_ms_median"] < 5
    assert set(r) >= {"actions", "build_s", "open_s", "query_ms_median", "query_ms_p95", "rss_mb", "db_bytes"}


def test_bench_library_refuses_nonsense_sizes(capsys):
    for argv in (["--actions", "0"], ["--queries", "-3"], ["--check", "x"]):
        with pytest.raises(SystemExit) as e:
            main(["bench", "library", *argv])
        assert e.value.code == 2
    err = capsys.readouterr().err
    assert (
        "--actions: must be at least 1, got 0" in err
        and "--queries: must be at least 1" in err
        and "expected an integer" in err
    )


def test_add_text_output_says_what_happened(tmp_path, capsys):
    db = str(tmp_path / "t.db")
    rc = main(["library", "--db", db, "add", "demo:I", "demo:I", str(tmp_path / "missing.csv")])
    out = capsys.readouterr().out.splitlines()
    assert rc == 2 and len(out) == 3
    assert out[0].startswith("demo:I: stored id 1,")
    assert out[1] == "demo:I: duplicate of action 1 (similarity 1.00); not stored, --force stores it"
    assert ": rejected " in out[2] and "missing.csv" in out[2]
    assert main(["library", "--db", db, "add", "--force", "demo:I"]) == 0
    assert "stored id 2," in (o := capsys.readouterr().out) and "(forced; matches 1, similarity 1.00)" in o


def test_add_warns_when_the_sensor_only_inferred_the_arms(tmp_path, capsys):
    import dataclasses

    import numpy as np

    from keyclone.source import load, write_csv

    sk = load("demo:II", frames=(0, 99))
    conf = np.ones_like(sk.confidence)
    clean = tmp_path / "clean.csv"
    write_csv(dataclasses.replace(sk, confidence=conf), clean)
    wrist = sk.joint_names.index("wrist_right")
    conf = conf.copy()
    conf[10:60, wrist] = 0.0  # half the frames: the right wrist was the sensor's guess
    guessed = tmp_path / "guessed.csv"
    write_csv(dataclasses.replace(sk, confidence=conf), guessed)
    db = str(tmp_path / "w.db")
    assert main(["library", "--db", db, "add", str(clean), str(guessed), "--json", "--force"]) == 0
    a, b = (json.loads(x) for x in capsys.readouterr().out.splitlines())
    assert a["inferred"] == 0.0 and "warning" not in a
    assert b["inferred"] == 0.5 and "50%" in b["warning"] and b["decision"] == "stored"
    assert main(["library", "--db", db, "add", str(guessed)]) == 0
    line = capsys.readouterr().out
    assert "duplicate of action" in line and "; warning: the sensor only inferred an elbow or wrist in 50%" in line
    assert load(guessed).inferred_fraction(("wrist_left",)) == 0.0  # that joint was always seen
