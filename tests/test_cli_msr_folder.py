"""Every bench that reads MSR Action3D takes its folder as --data, --msr or --msr-dir, and $KEYCLONE_MSR_DIR."""

import pytest

from keyclone.cli.main import build_parser, main


@pytest.mark.parametrize("bench, dest", [("dedupe", "data"), ("replay", "msr_dir"), ("link", "msr")])
@pytest.mark.parametrize("option", ["--data", "--msr", "--msr-dir"])
def test_the_three_spellings_name_the_same_folder(bench, dest, option):
    args = build_parser().parse_args(["bench", bench, option, "/some/where"])
    assert getattr(args, dest) == "/some/where"


def test_bench_dedupe_reads_the_folder_from_the_environment(tmp_path, monkeypatch, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setenv("KEYCLONE_MSR_DIR", str(empty))
    assert main(["bench", "dedupe", "--what", "dedupe"]) == 2
    err = capsys.readouterr().err
    assert "no MSR Action3D recordings" in err and str(empty) in err
    assert main(["bench", "dedupe", "--what", "dedupe", "--msr", str(empty)]) == 2  # the option works too
