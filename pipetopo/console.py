"""The ``pipetopo`` console script: the command line, imported under a guard.

Importing the CLI (click and the command table) takes the first few tenths of a second of every
command; a Ctrl-C there used to end in a traceback from the generated script. Caught here, it
ends as an interrupt anywhere else does: one line, exit 130, nothing done.
"""

from __future__ import annotations

import sys

EXIT_INTERRUPTED = 130  # as pipetopo.cli.main's


def main() -> None:
    """Console-script entry point (pyproject.toml ``[project.scripts]``)."""
    try:
        from pipetopo.cli.main import main as run
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted while starting; nothing was done\n")
        sys.exit(EXIT_INTERRUPTED)
    run()
