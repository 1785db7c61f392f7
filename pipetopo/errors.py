"""Domain errors of pipetopo.

Every error a user can cause by giving bad input is a :class:`PipetopoError`. The command line
turns each into a one-line message and exit code 2 in one place (``pipetopo.cli.main``); library users
catch them like any exception. Programming errors stay ordinary exceptions.
"""

from __future__ import annotations

from pathlib import Path


class PipetopoError(Exception):
    """Base class of every error caused by bad input.

    Parameters
    ----------
    message
        What is wrong, in one line.
    path
        The file the problem is in, if any.
    line
        The 1-based line number in ``path``, if known.
    """

    def __init__(self, message: str, path: str | Path | None = None, line: int | None = None):
        self.message = message
        self.path = Path(path) if path is not None else None
        self.line = line
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = ""
        if self.path is not None:
            where = f"{self.path}"
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        return f"{where}{self.message}"


class MissionError(PipetopoError):
    """A mission (folder, logs, images, MCAP) is missing, malformed or inconsistent."""


class ConfigError(PipetopoError):
    """A configuration file or override is malformed, mistyped or names an unknown key."""


class LayoutError(PipetopoError):
    """A surveyed layout (layout.yaml, GeoJSON) is malformed or inconsistent."""


class TruthError(PipetopoError):
    """A ground-truth file (truth.yaml) is malformed or does not fit its layout."""


class MapError(PipetopoError):
    """A map file (map.json, map.graphml) is malformed."""


class StageError(PipetopoError):
    """A stage could not process one item (a visit, a mission) and says why.

    Stages catch these per item so that the other items go on.
    """


class EvaluationError(PipetopoError):
    """An evaluation cannot be made (bad map/layout/truth pairing, a bound on a null metric, a
    missing optional extra)."""


class OutputError(PipetopoError):
    """An output folder cannot be used or written (a file, inside the mission, locked, full)."""


class BatchError(PipetopoError):
    """A batch run cannot start: a missing archive, bad options, an unreadable manifest."""


def bug_summary(err: BaseException) -> str:
    """``TypeName: first line of the message`` of an unexpected error, for a one-line report."""
    first = (str(err).strip().splitlines() or [""])[0]
    return f"{type(err).__name__}: {first}"
