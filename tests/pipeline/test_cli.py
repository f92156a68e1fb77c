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
