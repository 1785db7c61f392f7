"""pipetopo: metrically enhanced topological maps of buried pipe networks from robot missions."""

from typing import Any


def __getattr__(name: str) -> Any:
    # ``__version__`` read from the installed metadata when first asked for: importing
    # importlib.metadata took 25 to 40 ms of build-map's start-up (docs/speed.md, seventh pass).
    if name != "__version__":
        raise AttributeError(f"module 'pipetopo' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        found = version("pipetopo")
    except PackageNotFoundError:  # running from a source tree that was never installed
        found = "0.0.0+unknown"
    globals()["__version__"] = found
    return found
