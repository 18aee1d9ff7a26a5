"""``keyclone bench dedupe --manifest``: other people's recordings, the shipped thresholds, no tuning."""

import json

import pytest

from keyclone.bench import dedupe as ev
from keyclone.cli.main import main
from keyclone.errors import InputError
from keyclone.source import load, write_csv

QUIET = dict(log=lambda *a: None)


def _manifest(tmp_path, rows, header="path,subject,action,execution,frames,format"):
    p = tmp_path / "m.csv"
    p.write_text("\n".join([header, *rows]) + "\n")
    return p


def test_manifest_reads_subjects_actions_executions_and_frame_ranges(tmp_path):
    write_csv(load("demo:II:3"), tmp_path / "two.csv")
    m = _manifest(
        tmp_path,
        [
            "demo:I:1,7,wave,,0:119,",
            "demo:I:2,7,wave,,0:99,",
            "two.csv,7,point,5,,csv",  # relative to the manifest
            "demo:III:1,8,wave,2,10:70,auto",
        ],
    )
    items = ev.load_manifest(m, **QUIET)
    assert [(it.subject, it.action, it.execution) for it in items] == [
        (7, "wave", 1),
        (7, "wave", 2),
        (7, "point", 5),
        (8, "wave", 2),
    ]
    assert [len(it.counts) for it in items] == [120, 100, load(tmp_path / "two.csv").n_frames, 61]
    assert all(it.times_s[0] == 0 for it in items)
    assert "two.csv" in items[2].path


@pytest.mark.parametrize(
    "rows, header, line, words",
    [
        (["demo:I,1,a"], "path,subject", 1, "lacks action"),
        (["demo:I,one,a"], "path,subject,action", 2, "subject must be an integer"),
        (["demo:I,1,a", "demo:II,1"], "path,subject,action", 3, "2 fields"),
        (["demo:I,1,a,5-9"], "path,subject,action,frames", 2, "START:END"),
        (["demo:I,1,a,bvh"], "path,subject,action,format", 2, "unknown format"),
        (["demo:I,1,"], "path,subject,action", 2, "empty action"),
        ([",1,a"], "path,subject,action", 2, "empty path"),
    ],
)
def test_a_malformed_manifest_names_its_line(tmp_path, rows, header, line, words):
    with pytest.raises(InputError) as e:
        ev.load_manifest(_manifest(tmp_path, rows, header), **QUIET)
    assert e.value.line == line and words in e.value.message


def test_unreadable_recordings_are_skipped_and_logged_and_none_readable_is_an_error(tmp_path):
    (tmp_path / "bad.csv").write_text("not a skeleton\n")
    said = []
    items = ev.load_manifest(
        _manifest(tmp_path, ["bad.csv,1,a,,,csv", "demo:I,1,a,,0:50,", "missing.txt,1,b,,,"]), log=said.append
    )
    assert len(items) == 1 and len(said) == 2 and "line 2" in said[0] and "line 4" in said[1]
    with pytest.raises(InputError, match="no recording"):
        ev.load_manifest(_manifest(tmp_path, ["bad.csv,1,a,,,csv"]), **QUIET)
    with pytest.raises(InputError, match="cannot read"):
        ev.load_manifest(tmp_path / "nowhere.csv", **QUIET)


def _demo_rows(subject):
    # per subject: two executions (different noise seeds) of two actions, one of a third
    return [
        f"demo:I:{subject}1,{subject},I,,0:110,",
        f"demo:II:{subject}1,{subject},II,,0:110,",
        f"demo:I:{subject}2,{subject},I,,0:110,",
        f"demo:II:{subject}2,{subject},II,,0:110,",
        f"demo:IV:{subject}1,{subject},IV,,0:110,",
    ]


def test_untuned_run_reports_the_shipped_thresholds_and_leave_one_out(tmp_path):
    items = ev.load_manifest(_manifest(tmp_path, _demo_rows(1) + _demo_rows(2)), **QUIET)
    cache = {}
    r = ev.dedupe_figures(items, ev.KEYCLONE, cache, train=(), **QUIET)
    assert r["train_subjects"] == [] and "threshold_tuned_on_s01_s03" not in r and "held_out_all" not in r
    shipped = r["at_shipped_threshold"]
    assert shipped["threshold"] == ev.KEYCLONE.match.verify_threshold
    # the same figure as the library's own run at that threshold, subject by subject
    for s in (1, 2):
        want = ev.score([ev.simulate(ev.subject_order(items, s), ev.KEYCLONE, shipped["threshold"], cache)])
        assert shipped[f"s{s:02d}"] == want
    assert shipped["held_out"] == shipped["all"]  # nobody trained: everyone is held out
    assert shipped["all"]["tp"] + shipped["all"]["fn"] == 4  # two repetitions a subject
    assert "leave_one_subject_out" in r
    # with a training subject the tuned figures come back, and the held out are the others
    t = ev.dedupe_figures(items, ev.KEYCLONE, cache, train=(1,), **QUIET)
    assert t["train_subjects"] == [1] and "held_out_s02" in t and "held_out_s01" not in t
    assert t["at_shipped_threshold"] == dict(shipped, held_out=shipped["s02"])


def test_paper_method_without_training_subjects_starts_from_an_empty_codebook(tmp_path):
    items = ev.load_manifest(_manifest(tmp_path, _demo_rows(3)), **QUIET)
    r = ev.dedupe_figures(items, ev.PAPER, {}, train=(), **QUIET)
    assert r["codebook_groups_initial"] == 0 and r["at_shipped_threshold"]["threshold"] == 0.28
    assert "leave_one_subject_out" not in r  # one subject: nothing to leave out


def test_cli_manifest_storage_untuned(tmp_path, capsys):
    m = _manifest(tmp_path, _demo_rows(4)[:3])
    from keyclone.library.tracks import TrackConfig

    res = ev.storage_figures(ev.load_manifest(m, **QUIET), configs=[TrackConfig()], train=(), **QUIET)
    rows = res["curve"]
    assert "held_out_record_bytes_per_frame" in rows[0] and "train_s01_s03_record_bytes_per_frame" not in rows[0]
    assert rows[0]["error_deg"] < 2.0 and 0 < rows[0]["record_bytes_per_frame"] < rows[0]["bytes_per_frame"]
    assert (
        main(["bench", "dedupe", "--manifest", str(m), "--train-subjects", "none", "--what", "storage", "--json"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["train_subjects"] == [] and out["subjects"] == [4] and "dedupe" not in out
    assert [r["max_error_deg"] for r in out["storage"]["curve"]] == [1.0, 1.4, 1.97]


def test_cli_rejects_data_and_manifest_together_and_bad_subjects(tmp_path, capsys):
    m = _manifest(tmp_path, _demo_rows(1))
    assert main(["bench", "dedupe", "--manifest", str(m), "--data", str(tmp_path), "--what", "storage"]) == 2
    assert "not both" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["bench", "dedupe", "--manifest", str(m), "--train-subjects", "1,x"])
