"""The ``pipeline`` CLI skeleton: help everywhere, one-line errors, exit code 2, --debug tracebacks."""

from __future__ import annotations

import subprocess
import sys

import pytest

from pipeline.cli import GROUPS, build_parser, main


def test_every_group_and_command_has_help(capsys):
    parser = build_parser()
    for group in GROUPS:
        with pytest.raises(SystemExit) as e:
            parser.parse_args([group, "--help"])
        assert e.value.code == 0
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for gname, gparser in sub.choices.items():
        gsub = [a for a in gparser._actions if a.__class__.__name__ == "_SubParsersAction"]
        for cname in (gsub[0].choices if gsub else {}):
            with pytest.raises(SystemExit) as e:
                parser.parse_args([gname, cname, "--help"])
            assert e.value.code == 0
            assert "usage:" in capsys.readouterr().out


def test_data_error_is_one_line_exit_2(tmp_path, capsys):
    assert main(["data", "check", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {tmp_path / 'missing'}: not a folder"]


def test_debug_shows_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pipeline.cli", "--debug", "data", "check", str(tmp_path / "x")],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "Traceback" in r.stderr and "DataError" in r.stderr


def test_no_group_prints_help(capsys):
    assert main([]) == 0
    assert "GROUP" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ["run", "completion", "--debug"],
    ["run", "detection", "--debug", "--split", "val"],
    ["run", "detection", "--split", "val", "--debug"],
    ["data", "check", "somewhere", "--debug"],
    ["run", "--debug", "completion"],
    ["--debug", "run", "completion"],
])
def test_debug_is_accepted_after_the_group_or_command(argv):
    args = build_parser().parse_args(argv)
    assert args.debug is True


def test_debug_defaults_to_false_below_the_top_level():
    assert build_parser().parse_args(["run", "completion"]).debug is False
    assert build_parser().parse_args(["data", "check", "somewhere"]).debug is False


def test_debug_after_the_command_lets_the_data_error_through(tmp_path, capsys):
    from pipeline.errors import DataError

    missing = tmp_path / "missing"
    with pytest.raises(DataError, match="not a folder") as e:
        main(["data", "check", str(missing), "--debug"])
    assert e.value.path == str(missing)
    assert capsys.readouterr().err == ""  # no one-line error: the exception itself propagates


@pytest.mark.parametrize("argv", [["run", "completion", "--max-frames", "0"],
                                  ["run", "completion", "--max-frames", "-3"],
                                  ["run", "postprocess-sweep", "--max-frames", "0"],
                                  ["run", "slam", "--seq", "00", "--max-frames", "0"],
                                  ["run", "slam", "--seq", "00", "--runs", "0"]])
def test_frame_and_run_counts_must_be_positive(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2 and "must be a positive integer" in capsys.readouterr().err
