"""The file contract as code: JSON Schemas of map.json and report.json, and ``validate_file``.

``map.schema.json`` and ``report.schema.json`` (draft 2020-12) ship in this package; copies
are in docs/schemas/. ``pipetopo validate FILE`` is the command line of :func:`validate_file`.
"""

from pipetopo.schemas.validate import (
    KINDS,
    Problem,
    Validation,
    check_json,
    detect_kind,
    schema,
    validate_file,
)

__all__ = ["KINDS", "Problem", "Validation", "check_json", "detect_kind", "schema", "validate_file"]
