"""The 208 MCAP files of ../shared/data/mcap-corpus, none a mission: one clear line each.

For every file, ``inspect`` and ``build-map`` exit with code 2 and exactly one ``error:`` line
(a valid file: not a mission and the topics it holds; a damaged one: what is wrong and where),
with no traceback, within a time limit and under an address-space limit of 2 GB. One child
process runs the CLI's own code path (click's runner over ``pipetopo.cli.main.cli``) over every file, so
the test costs one interpreter start-up; a few true ``pipetopo`` runs check the real entry point.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

CHILD = r"""
import json, resource, sys, tempfile
resource.setrlimit(resource.RLIMIT_AS, (2 * 1024**3, 2 * 1024**3))
import functools
from click.testing import CliRunner
import pipetopo.config as settings
from pipetopo.cli.main import cli as group
# Reading default.yaml costs ~75 ms a command; the same configuration serves every file.
original = settings.load_config
cached = functools.lru_cache(maxsize=None)(lambda files, overrides: original(list(files), list(overrides)))
settings.load_config = lambda files=(), overrides=(): cached(tuple(files), tuple(overrides))
import pipetopo.cli.common as common
if hasattr(common, "load_config"):  # imported by name there: the same cache
    common.load_config = settings.load_config
corpus, files = sys.argv[1], json.loads(sys.argv[2])
runner, out = CliRunner(), tempfile.mkdtemp()
results = []
for name in files:
    for command in (["inspect"], ["build-map", "--out", out + "/map"]):
        result = runner.invoke(group, [command[0], corpus + "/" + name, *command[1:]])
        results.append({"file": name, "command": command[0], "code": result.exit_code,
                        "stderr": result.stderr, "stdout": result.stdout,
                        "exception": None if result.exception is None
                        or isinstance(result.exception, SystemExit)
                        else repr(result.exception)})
print(json.dumps(results))
"""


@pytest.fixture
def corpus(shared_data: Path) -> Path:
    folder = shared_data / "mcap-corpus"
    if not (folder / "index.json").is_file():
        pytest.skip("mcap-corpus is not present")
    return folder


def test_every_corpus_file_gets_one_error_line(corpus: Path) -> None:
    files = json.loads((corpus / "index.json").read_text())
    assert len(files) == 208
    run = subprocess.run(
        [sys.executable, "-c", CHILD, str(corpus), json.dumps(files)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    results = json.loads(run.stdout)
    assert len(results) == 2 * len(files)
    for item in results:
        lines = [line for line in item["stderr"].splitlines() if line.strip()]
        where = f"{item['command']} {item['file']}: {item['stderr']!r}"
        assert item["code"] == 2, where
        assert item["exception"] is None and "Traceback" not in item["stderr"] + item["stdout"], where
        assert len(lines) == 1 and lines[0].startswith("error: "), where
        assert item["file"] in lines[0], where
        if item["file"].startswith("valid/"):
            assert "not a pipetopo mission" in lines[0] and "topics found: " in lines[0], where
            if "Message" in item["file"]:
                assert "/example (" in lines[0], where
        else:
            assert "not a pipetopo mission" not in lines[0].split(";")[0], where
            assert any(w in lines[0] for w in ("byte", "empty", "magic")), where


@pytest.mark.parametrize(("command", "name"), [("build-map", "damaged/huge-record-length.mcap")])
def test_the_real_command_line(corpus: Path, tmp_path: Path, command: str, name: str) -> None:
    extra = ["--out", str(tmp_path / "map")] if command == "build-map" else []
    pipetopo = Path(sys.executable).with_name("pipetopo")
    run = subprocess.run(
        [str(pipetopo), command, str(corpus / name), *extra],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("error: ") and "Traceback" not in run.stderr
    assert not (tmp_path / "map").exists()
