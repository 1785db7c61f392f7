"""Running pipetopo as a user does, in a subprocess, with faults injected where a test needs them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

from tests.conftest import REPO, TINY_MISSION

# Run the command line with a hook executed first (a patched write, a signal at a chosen instant).
LAUNCHER = """
import sys
{hook}
sys.argv = ["pipetopo", *sys.argv[1:]]
from pipetopo.cli.main import main
main()
"""


def pipetopo(
    *args: str,
    hook: str = "",
    timeout: float = 120.0,
    wait: bool = True,
) -> subprocess.CompletedProcess[str] | subprocess.Popen[str]:
    """``pipetopo ARGS`` in a fresh interpreter; ``hook`` is Python run before the command."""
    code = LAUNCHER.format(hook=textwrap.dedent(hook))
    command = [sys.executable, "-c", code, *args]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    if not wait:
        return subprocess.Popen(
            command, cwd=REPO, env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
    return subprocess.run(
        command, cwd=REPO, env=env, text=True, capture_output=True, timeout=timeout, check=False
    )


def tiny_copy(target: Path) -> Path:
    """A writable copy of the tiny fixture mission (3 visits of 4 images, 32x24)."""
    shutil.copytree(TINY_MISSION, target)
    return target


def outputs(out: Path) -> dict[str, bytes]:
    """Every published file of an output folder but the timings (reports/, run.json)."""
    root = out.resolve()
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.parent.name != "reports" and p.name != "run.json"
    }


def one_line_error(stderr: str) -> str:
    """The single ``error:`` line of a refused run (asserting there is no traceback)."""
    assert "Traceback" not in stderr, stderr
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, stderr
    return errors[0]


def cli(*args: str) -> tuple[int, str, str]:
    """``pipetopo ARGS`` in this process (fast): exit code, stdout, stderr."""
    from click.testing import CliRunner
    from pipetopo.cli.main import cli as group

    result = CliRunner().invoke(group, list(args))
    return result.exit_code, result.stdout, result.stderr
