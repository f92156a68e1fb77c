"""One module per CLI command family. Each module defines ``register(groups)``.

``groups`` maps a group name (``data``, ``run``, ``train``, ``eval``, ``compare``, ``bench``, ``slam``) to
an argparse sub-parsers object; a command adds its parser there and sets ``func`` to a ``run(args) -> int``.
A module may also define ``register_top(top)``: ``top`` is the top-level sub-parsers object, for a command that
belongs to no group (``pipeline complete``). The CLI discovers every module in this package, so adding a command
means adding a module.
"""
