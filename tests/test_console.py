"""The console script: a Ctrl-C while the command line is still importing is one line, exit 130."""

from __future__ import annotations

import builtins
from importlib.metadata import entry_points

import pytest

from pipetopo import console


def test_ctrl_c_while_the_cli_imports_is_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = builtins.__import__

    def interrupted(name: str, *args: object, **kwargs: object) -> object:
        if name == "pipetopo.cli.main":
            raise KeyboardInterrupt
        return real(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", interrupted)
    with pytest.raises(SystemExit) as exited:
        console.main()
    assert exited.value.code == 130
    assert capsys.readouterr().err == "error: interrupted while starting; nothing was done\n"


def test_the_installed_script_is_the_guarded_entry() -> None:
    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "pipetopo"]
    assert script.value == "pipetopo.console:main"
