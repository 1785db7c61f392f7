"""A long-lived pipetopo process for the property test: one example per line, under a memory limit.

Reads JSON lines ``{"args": [...]}`` on stdin, runs ``pipetopo ARGS`` in this process (the
imports are paid once, not per example) and answers ``{"code", "stdout", "stderr",
"exception"}`` on stdout. ``RLIMIT_AS`` is set first: an example that would allocate past it
fails here (MemoryError, or the process dies), never on the machine.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import traceback


def main() -> None:
    limit = int(sys.argv[1])
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    answers = os.fdopen(os.dup(1), "w", buffering=1)
    from click.testing import CliRunner
    from pipetopo.cli.main import cli

    runner = CliRunner()
    for line in sys.stdin:
        request = json.loads(line)
        result = runner.invoke(cli, request["args"])
        exception = None
        if result.exception is not None and not isinstance(result.exception, SystemExit):
            exception = "".join(traceback.format_exception(result.exception))[-4000:]
        answers.write(
            json.dumps(
                {
                    "code": result.exit_code,
                    "stdout": result.stdout[-4000:],
                    "stderr": result.stderr[-4000:],
                    "exception": exception,
                }
            )
            + "\n"
        )


if __name__ == "__main__":
    main()
