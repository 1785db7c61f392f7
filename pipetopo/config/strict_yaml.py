"""Strict, bounded YAML reading shared by configurations, missions and layouts.

YAML is only ever read with a safe loader (libyaml's ``CSafeLoader`` where installed, else
``yaml.safe_load``); every failure becomes one PipetopoError naming the file and line.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from pipetopo.errors import ConfigError, PipetopoError

# Largest YAML file read (bytes): mission.yaml, configurations and layouts are a few kB; a
# larger one is a wrong file, and its parse would be bounded only by memory.
MAX_YAML_BYTES = 16 * 1024 * 1024
# Deepest nesting accepted: real files nest 3 or 4 levels; PyYAML recurses per level and a
# 1000-deep file would end in a RecursionError.
MAX_YAML_DEPTH = 64
_MERGE_TAG = "tag:yaml.org,2002:merge"


def shown(value: Any) -> str:
    """A YAML value as an error message shows it, in YAML's words, not Python's: ``true (a
    boolean)``, ``null (no value)``, ``a mapping``, ``'abc' (text)``; numbers and lists as written."""
    if isinstance(value, bool):
        return f"{'true' if value else 'false'} (a boolean)"
    if value is None:
        return "null (no value)"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, str):
        return f"{value!r} (text)"
    if isinstance(value, Sequence):
        return f"a list {list(value)!r}" if len(repr(list(value))) <= 60 else f"a list of {len(value)} items"
    return repr(value)


class _UniqueKeys:
    """A safe loader's mapping constructor that refuses a key given twice in one mapping.

    PyYAML keeps the last value of a repeated key without a word, so a second ``stitch:`` block
    would silently replace the first. Merge keys (``<<``) may still be overridden, as YAML says.
    """

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            first: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG or not isinstance(key_node, yaml.ScalarNode):
                    continue
                key = self.construct_object(key_node)  # type: ignore[attr-defined]
                if key in first:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping",
                        node.start_mark,
                        f"found duplicate key {key!r} (first given on line {first[key] + 1})",
                        key_node.start_mark,
                    )
                first[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)  # type: ignore[misc]

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        """The value of ``node``; one it cannot hold (``ValueError``) becomes a YAML error at its line."""
        try:
            return super().construct_object(node, deep)  # type: ignore[misc]
        except ValueError as err:  # the innermost node's: outer ones see a ConstructorError
            raise yaml.constructor.ConstructorError(None, None, _unheld(err), node.start_mark) from err


def _unheld(err: ValueError) -> str:
    """Why a scalar has no Python value: int() of over 4300 digits (Python's int-string limit),
    month 13 of a date."""
    reason = "an integer of over 4300 digits" if "digits" in str(err) else str(err)
    return f"{reason} (a value YAML's types cannot hold)"


class _FastLoader(_UniqueKeys, getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """libyaml's parser where installed, with unique keys."""


class _PythonLoader(_UniqueKeys, yaml.SafeLoader):
    """PyYAML's own parser (its messages), with unique keys."""


_FAST_LOADER = _FastLoader


def _nesting_depth(text: str) -> int:
    """An upper bound of the flow and block nesting depth of YAML text, without parsing it."""
    depth = deepest = 0
    for char in text:
        if char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth = max(depth - 1, 0)
    indents = {len(line) - len(line.lstrip(" -")) for line in text.splitlines() if line.strip()}
    return max(deepest, len(indents))


def check_keys(
    data: Mapping[Any, Any],
    allowed: Sequence[str],
    where: str,
    error: type[PipetopoError] = ConfigError,
    path: str | Path | None = None,
    prefix: str = "",
) -> None:
    """Reject a mapping read from YAML that holds a key not in ``allowed``: the strict check.

    The message names the first unknown key (sorted, so it is the same on every run), ``where``
    it is (``"camera"``, ``"node J3"``) and every allowed key, as one ``error`` naming ``path``;
    ``prefix`` is put before the key's name (``"stitch."``).
    """
    unknown = sorted(str(k) for k in data if k not in allowed)
    if unknown:
        raise error(
            f"unknown key '{prefix}{unknown[0]}' in {where}; allowed keys: {', '.join(allowed)}", path
        )


_NULL_TAG = "tag:yaml.org,2002:null"


def _segments(key_path: str) -> tuple[str | None, ...]:
    """``"nodes[].id"`` as ``("nodes", None, "id")``: None stands for every item of a list."""
    parts: list[str | None] = []
    for part in key_path.split("."):
        name = part.removesuffix("[]")
        parts.append(name)
        if name != part:
            parts.append(None)
    return tuple(parts)


def _typed(data: Any, segments: Sequence[str | None]) -> bool:
    """Whether a value at ``segments`` in ``data`` is neither text nor null (YAML typed it)."""
    if not segments:
        return data is not None and not isinstance(data, str)
    head, rest = segments[0], segments[1:]
    if head is None:
        return isinstance(data, list) and any(_typed(item, rest) for item in data)
    return isinstance(data, dict) and head in data and _typed(data[head], rest)


def _restore(data: Any, node: yaml.Node, segments: Sequence[str | None]) -> Any:
    """``data`` (constructed from ``node``) with each plain scalar at ``segments`` that YAML
    typed given back as the text written; collections are updated in place."""
    if not segments:
        plain = isinstance(node, yaml.ScalarNode) and not node.style  # libyaml says "", PyYAML None
        typed = data is not None and not isinstance(data, str)
        return node.value if plain and typed and node.tag != _NULL_TAG else data
    head, rest = segments[0], segments[1:]
    if head is None:
        if isinstance(data, list) and isinstance(node, yaml.SequenceNode) and len(node.value) == len(data):
            data[:] = [
                _restore(item, item_node, rest) for item, item_node in zip(data, node.value, strict=True)
            ]
        return data
    if isinstance(data, dict) and isinstance(node, yaml.MappingNode) and head in data:
        # The last pair of a key is the one the dict kept: a merge key's (``<<: *base``) pairs
        # are put before the mapping's own when it is constructed, and an own key overrides them.
        for key_node, value_node in reversed(node.value):
            if isinstance(key_node, yaml.ScalarNode) and key_node.value == head:
                data[head] = _restore(data[head], value_node, rest)
                break
    return data


def _as_written(data: Any, root: yaml.Node | None, key_paths: Sequence[str]) -> Any:
    """``data`` with each value at ``key_paths`` (``"name"``, ``"nodes[].id"``, ``"visits[]"``)
    whose plain (unquoted) scalar YAML read as a boolean, number or date (``yes``, ``0012``,
    ``12:30:00``, ``2024-03-02``) given back as the text written (``root``: the document's
    composed node, which ``data`` was constructed from); null stays None."""
    paths = [_segments(k) for k in key_paths]
    if root is None or not any(_typed(data, segments) for segments in paths):
        return data  # every value already text
    for segments in paths:
        data = _restore(data, root, segments)
    return data


def parse_yaml(
    text: str,
    path: str | Path | None,
    error: type[PipetopoError] = ConfigError,
    text_keys: Sequence[str] = (),
) -> Any:
    """Parse YAML text safely (``yaml.safe_load``), every failure one ``error`` naming the line.

    A key given twice in one mapping is refused (PyYAML would keep the last silently).

    Parameters
    ----------
    text
        The YAML document.
    path
        The file it came from (for messages), or None.
    error
        The PipetopoError subclass raised (ConfigError, MissionError, LayoutError).
    text_keys
        Key paths of values that are text (names, ids): a top-level key (``name``), a key of
        every item of a list (``nodes[].id``) or every item itself (``visits[]``). An unquoted
        value YAML would read as another type (``name: yes`` a boolean, ``id: 0012`` the octal
        number 10, ``name: 2024-03-02`` a date) is kept as the text written; null stays None.
    """
    data, root = _parse(text, path, error)
    return _as_written(data, root, text_keys) if text_keys else data


def _load(text: str, loader_class: type[yaml.SafeLoader]) -> tuple[Any, yaml.Node | None]:
    """The document's data and the composed node it was built from (``yaml.load``, keeping the
    node: text keys are then given back as written without parsing the text twice)."""
    loader = loader_class(text)
    try:
        root = loader.get_single_node()
        return (None if root is None else loader.construct_document(root)), root
    finally:
        loader.dispose()


def _parse(text: str, path: str | Path | None, error: type[PipetopoError]) -> tuple[Any, yaml.Node | None]:
    if len(text) > MAX_YAML_BYTES:
        raise error(
            f"YAML file of {len(text)} bytes is larger than {MAX_YAML_BYTES}; not a pipetopo file", path
        )
    if _nesting_depth(text) > MAX_YAML_DEPTH:
        raise error(f"YAML nested more than {MAX_YAML_DEPTH} levels deep; not a pipetopo file", path)
    try:
        # libyaml's parser (15x quicker on configs/default.yaml) builds the same objects through
        # the same SafeConstructor; any failure is parsed again in Python for its usual message.
        return _load(text, _FAST_LOADER)
    except (yaml.YAMLError, RecursionError, ValueError):
        pass
    try:
        return _load(text, _PythonLoader)  # a SafeLoader: no arbitrary objects
    except ValueError as err:  # a value no Python type holds, raised outside construct_object
        raise error(f"malformed YAML: {_unheld(err)}", path) from err
    except RecursionError as err:
        raise error(f"YAML nested too deeply (more than {MAX_YAML_DEPTH} levels)", path) from err
    except yaml.YAMLError as err:
        # A constructor refusal may carry only its context (base-60 integers of 1,000 places).
        mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
        problem = getattr(err, "problem", None)
        context = getattr(err, "context", None)
        if problem and context:
            problem = f"{problem} ({context})"
        lines = str(err).strip().splitlines()
        message = problem or (lines[0] if lines else type(err).__name__)
        raise error(f"malformed YAML: {message}", path, mark.line + 1 if mark else None) from err


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file safely, wrapping every failure in :class:`ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, "strerror", None) or err
        raise ConfigError(f"cannot read configuration: {reason}", path) from err
    return parse_yaml(text, path)
