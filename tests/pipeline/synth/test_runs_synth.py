"""``pipeline data synth`` (the CLI over :func:`pipeline.synth.render_world`)."""

from __future__ import annotations

from pipeline.cli import main


def test_cli_reuses_a_finished_tree(tiny_root, tiny_seed, capsys):
    assert main(["data", "synth", "--out", str(tiny_root), "--preset", "tiny", "--seed", str(tiny_seed)]) == 0
    out = capsys.readouterr().out
    assert "up to date" in out and "points per scan" in out


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    code = main(["data", "synth", "--out", str(tmp_path / "w"), "--preset", "tiny",
                 "--trajectory", str(tmp_path / "missing.txt")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "trajectory file not found" in err[0]
    assert not (tmp_path / "w").exists()


def test_cli_refuses_a_trajectory_too_short_before_rendering(tmp_path, capsys):
    short = tmp_path / "short.txt"
    short.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 3)
    code = main(["data", "synth", "--out", str(tmp_path / "w"), "--preset", "tiny", "--trajectory", str(short)])
    err = capsys.readouterr().err
    assert code == 2 and "the trajectory has 3 poses, the preset needs 10" in err
    assert not (tmp_path / "w").exists() and not (tmp_path / "w.partial").exists()
