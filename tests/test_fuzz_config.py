"""Fuzzing the config loader: any TOML document gives a Config or a one-line ConfigError naming a key.

Rules:
- Three sources of documents: arbitrary text (mostly TOML syntax errors), random TOML tables (random
  keys, values and nesting, some of them real section and key names), and mutations of the shipped
  reference config.toml (a leaf replaced by a random value, a key deleted, renamed or added, a table
  replaced by a scalar, a scalar by a table).
- The loader may only ever return a `Config` or raise `ConfigError`; never another exception. A
  ConfigError is one line; it names a key path whose first part is in the document, except for a TOML
  syntax error (no key: the parser's line and column say where).
- Short and seeded in CI (derandomized profile); longer with AVISD_FUZZ=long (AVISD_FUZZ_EXAMPLES).
"""

from __future__ import annotations

import copy
import datetime as dt
import tomllib
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import given
from hypothesis import strategies as st

from avisd import config as configmod
from avisd.config import Config, ConfigError
from tests.fuzzing import fuzz_profile

FUZZ = fuzz_profile("avisd-fuzz", ci_examples=100, long_examples=5000)

REFERENCE_PATH = Path(__file__).resolve().parent.parent / "config.toml"
REFERENCE: dict[str, Any] = tomllib.loads(REFERENCE_PATH.read_text(encoding="utf-8"))


def _paths(doc: Any, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """Every key path in a parsed document (tables and leaves)."""
    out: list[tuple[str, ...]] = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((*prefix, k))
            out += _paths(v, (*prefix, k))
    return out


REF_PATHS = _paths(REFERENCE)
REAL_NAMES = sorted({p[-1] for p in REF_PATHS})

names = st.one_of(
    st.sampled_from(REAL_NAMES),
    st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=0, max_size=12),
)
scalars = st.one_of(
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.datetimes(min_value=dt.datetime(1, 1, 1), max_value=dt.datetime(9999, 12, 31)),
    st.dates(),
    st.times(),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=5), st.dictionaries(names, inner, max_size=5)),
    max_leaves=20,
)
documents = st.dictionaries(st.one_of(st.sampled_from(sorted(REFERENCE)), names), values, max_size=8)


def check_outcome(text: str, doc: dict[str, Any] | None) -> None:
    """The one property: a Config, or a ConfigError that is one line and names a key in `doc`."""
    try:
        cfg = configmod.loads(text, "fuzz.toml")
    except ConfigError as exc:
        message = str(exc)
        assert message.startswith("fuzz.toml: ")
        assert "\n" not in message and "\r" not in message, message
        if exc.key == "":
            assert doc is None or exc.message.startswith("TOML syntax error"), message
            return
        assert doc is not None, message
        tops = [*doc, "joints"]  # joints.Mx: a missing joint (the cross-section check)
        quoted = exc.key.startswith('"')  # a key that is not a bare key is quoted, e.g. "a\nb"
        assert quoted or any(exc.key == k or exc.key.startswith((f"{k}.", f"{k}[")) for k in tops), message
        return
    assert isinstance(cfg, Config)


def _dump(doc: dict[str, Any]) -> str | None:
    try:
        return tomli_w.dumps(doc)
    except (TypeError, ValueError):  # tomli_w cannot write e.g. arrays mixing tables and scalars
        return None


@FUZZ
@given(text=st.text(max_size=400))
def test_arbitrary_text_gives_config_or_config_error(text):
    try:
        doc: dict[str, Any] | None = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        doc = None
    check_outcome(text, doc)


@FUZZ
@given(doc=documents)
def test_random_toml_tables_give_config_or_config_error_naming_a_key(doc):
    text = _dump(doc)
    if text is None:
        return
    check_outcome(text, tomllib.loads(text))


def _get(doc: dict[str, Any], path: tuple[str, ...]) -> Any:
    node: Any = doc
    for k in path:
        node = node[k]
    return node


def _mutate(doc: dict[str, Any], data: st.DataObject) -> None:
    paths = _paths(doc)
    if not paths:
        return
    path = data.draw(st.sampled_from(paths))
    parent = _get(doc, path[:-1])
    key = path[-1]
    op = data.draw(st.sampled_from(["replace", "delete", "rename", "add", "typo", "wrap", "nudge"]))
    if op == "replace":
        parent[key] = data.draw(values)
    elif op == "delete":
        del parent[key]
    elif op == "rename":
        parent[data.draw(names)] = parent.pop(key)
    elif op == "add":
        parent[data.draw(names)] = data.draw(values)
    elif op == "typo":
        if key:
            i = data.draw(st.integers(0, len(key) - 1))
            parent[key[:i] + key[i + 1 :]] = parent.pop(key)
    elif op == "wrap":
        parent[key] = {key: parent[key]} if not isinstance(parent[key], dict) else 1
    elif op == "nudge":  # numbers just outside or inside their range, the loader's bounds
        v = parent[key]
        if isinstance(v, int | float) and not isinstance(v, bool):
            parent[key] = data.draw(st.sampled_from([v * 10, -v, v + 1, v - 1, 0, float(v) * 1.0001]))


@FUZZ
@given(data=st.data(), n=st.integers(1, 4))
def test_mutated_reference_config_gives_config_or_config_error_naming_a_key(data, n):
    doc = copy.deepcopy(REFERENCE)
    for _ in range(n):
        _mutate(doc, data)
    text = _dump(doc)
    if text is None:
        return
    check_outcome(text, tomllib.loads(text))


@FUZZ
@given(data=st.data())
def test_truncated_or_spliced_reference_text_gives_config_or_config_error(data):
    text = REFERENCE_PATH.read_text(encoding="utf-8")
    a = data.draw(st.integers(0, len(text)))
    b = data.draw(st.integers(a, len(text)))
    insert = data.draw(st.text(max_size=30))
    mutated = text[:a] + insert + text[b:]
    try:
        doc: dict[str, Any] | None = tomllib.loads(mutated)
    except tomllib.TOMLDecodeError:
        doc = None
    check_outcome(mutated, doc)


def test_an_empty_key_is_named_in_the_error():
    with pytest.raises(ConfigError) as info:
        configmod.loads('"" = 1\n', "fuzz.toml")
    assert info.value.key == '""'
    assert str(info.value).startswith('fuzz.toml: "": unknown key')


def test_a_key_with_a_newline_gives_a_one_line_error():
    with pytest.raises(ConfigError) as info:
        configmod.loads('[loop]\n"period\\ns" = 1\n', "fuzz.toml")
    assert "\n" not in str(info.value)


def test_the_reference_config_itself_loads():
    assert isinstance(configmod.loads(REFERENCE_PATH.read_text(encoding="utf-8")), Config)
