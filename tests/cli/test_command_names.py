"""Bare `rlseg` shows its help; a mistyped command gets the nearest name."""

from rlseg_core.cli import main


def test_bare_rlseg_prints_its_help(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: rlseg") and "segment" in out and "evaluate" in out


def test_a_mistyped_command_is_named_with_the_nearest_one(capsys):
    assert main(["segmnet", "--rgb", "x.png"]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'segmnet' (did you mean 'segment'?)" in err
    assert main(["frobnicate"]) == 2
    assert "did you mean" not in capsys.readouterr().err
