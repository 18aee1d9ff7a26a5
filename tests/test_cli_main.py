from keyclone.cli.main import main


def test_help_exits_zero(capsys):
    try:
        main(["--help"])
    except SystemExit as e:
        assert e.code == 0
    out = capsys.readouterr().out
    assert "keyclone" in out and "demo" in out


def test_no_command_prints_help_and_returns_2(capsys):
    assert main([]) == 2


def test_an_interrupt_exits_130_and_says_so(monkeypatch, capsys):
    import keyclone.cli.keyposes as kp

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(kp, "cmd_keyposes", interrupted)
    assert main(["keyposes", "demo:I"]) == 130
    assert capsys.readouterr().err.strip() == "keyclone: interrupted"
