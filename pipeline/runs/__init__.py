"""One module per CLI command family. Each module defines ``register(groups)``.

``groups`` maps a group name (``data``, ``run``, ``train``, ``eval``, ``compare``, ``bench``, ``slam``) to
an argparse sub-parsers object; a command adds its parser there and sets ``func`` to a ``run(args) -> int``.
The CLI discovers every module in this package, so adding a command means adding a module.
"""
