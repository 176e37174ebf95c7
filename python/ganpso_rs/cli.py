"""The ``ganpso`` command (console script of ``pip install .``; also ``python -m ganpso_rs``).

It runs the Rust command line (``ganpso_rs.cli`` of the crate, the same code as the standalone
binary) through ``_core.cli_main``; ``reproduce`` and ``sweep`` are implemented in Python
(``ganpso_rs.reproduce.main`` / ``ganpso_rs.sweep.main``), and ``demo`` (a kinematics table,
Python only) is handled here.
"""

from __future__ import annotations

import sys
from typing import Optional


def main(argv: Optional[list[str]] = None) -> int:
    """Runs ``ganpso ARGS`` (default: ``sys.argv[1:]``) and returns the exit status."""
    from . import _core

    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["demo"]:
        from .__main__ import demo_main

        return demo_main(argv[1:])
    sys.stdout.flush()
    try:
        out = _core.cli_main(argv)
    except KeyboardInterrupt:
        return 130
    if isinstance(out, int):
        return out
    command, args = out
    if command == "reproduce":
        from .reproduce import main as run
    else:
        from .sweep import main as run
    return run(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
