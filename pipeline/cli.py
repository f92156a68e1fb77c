"""The ``pipeline`` command: argument parsing only; every command's work lives in ``pipeline.runs``.

Bad input raises :class:`~pipeline.errors.DataError`; it is printed as one line ``error: <path>: <problem>``
and the exit code is 2 (``--debug`` shows the traceback instead). ``--debug`` is accepted anywhere on the line:
``pipeline --debug run detection``, ``pipeline run --debug detection`` and ``pipeline run detection --debug``.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import Optional, Sequence

from pipeline import __version__
from pipeline.errors import DataError
from pipeline.procutil import avoid_transparent_hugepages

GROUPS = {
    "data": "inspect and generate KITTI-layout data (check, synth)",
    "run": "run an experiment end to end (completion, detection, slam, ablations)",
    "train": "train a model (completion, detection)",
    "eval": "score predictions with the official KITTI metrics (depth, detection, odometry)",
    "compare": "compare finished runs side by side",
    "bench": "measure speed figures into results/bench.json",
    "export": "export a trained model (onnx)",
    "slam": "SLAM tools (vocabulary building)",
}
DEBUG_HELP = "show tracebacks instead of one-line errors"


def build_parser() -> argparse.ArgumentParser:
    """The full parser: one sub-command group per entry of ``GROUPS``, filled by ``pipeline.runs`` modules
    (``register(groups)``), and the top-level commands those modules add (``register_top(top)``, e.g.
    ``pipeline complete``)."""
    parser = argparse.ArgumentParser(
        prog="pipeline",
        description="DenseLiDAR depth completion and its downstream experiments on KITTI layouts. "
        "Every run command works on the embedded synthetic world by default and on a real KITTI tree "
        "given with --data PATH.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    top = parser.add_subparsers(dest="group", metavar="GROUP")
    groups = {}
    for name, help_text in GROUPS.items():
        p = top.add_parser(name, help=help_text, description=help_text)
        groups[name] = p.add_subparsers(dest="command", metavar="COMMAND")
        p.set_defaults(_group_parser=p)
    import pipeline.runs as runs_pkg

    for mod in sorted(pkgutil.iter_modules(runs_pkg.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"pipeline.runs.{mod.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(groups)
        register_top = getattr(module, "register_top", None)
        if register_top is not None:
            register_top(top)
    for sub in top.choices.values():
        _accept_debug(sub)
    return parser


def _accept_debug(parser: argparse.ArgumentParser) -> None:
    """Let ``--debug`` follow a group or command too (``pipeline run detection --debug``), recursively.

    The flag's default is SUPPRESS below the top level, so a sub-parser that was not given it leaves the top
    level's value alone (argparse copies every attribute a sub-parser sets over its parent's).
    """
    if not any("--debug" in a.option_strings for a in parser._actions):
        parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _accept_debug(child)


def main(argv: Optional[Sequence[str]] = None) -> int:
    avoid_transparent_hugepages()  # before the subcommands import NumPy (see pipeline.procutil)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "group", None):
        parser.print_help()
        return 0
    func = getattr(args, "func", None)
    if func is None:
        args._group_parser.print_help()
        return 0
    try:
        return int(func(args) or 0)
    except DataError as e:
        if args.debug:
            raise
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
