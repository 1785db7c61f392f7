"""The geometry tests' scenes now live in the library (pipetopo.simulate.scenes), where the
benchmarks take them from too; this name stays for the tests that import it."""

from pipetopo.simulate.scenes import (  # noqa: F401
    MATERIALS,
    RenderedVisit,
    darker,
    heading_errors,
    random_scene,
    render_visit,
)
