"""Hypothesis profiles of the reliability property test (tests/reliability/test_property.py).

``reliability-ci`` is what CI runs (a few dozen examples, well under a minute);
``reliability-long`` is the run by hand whose result docs/reliability.md gives. Chosen with
``PIPETOPO_RELIABILITY_PROFILE``; only that test uses them (no profile is loaded globally).
"""

from __future__ import annotations

from hypothesis import settings

settings.register_profile("reliability-ci", max_examples=30, deadline=None, derandomize=True, print_blob=True)
settings.register_profile("reliability-long", max_examples=2000, deadline=None, print_blob=True)
