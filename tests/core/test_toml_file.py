"""Writing TOML: what tomllib reads back is what was written."""

from __future__ import annotations

import tomllib

from hypothesis import given, settings
from hypothesis import strategies as st

from core.toml_file import toml_text

keys = st.text(st.characters(min_codepoint=32, max_codepoint=0x2FF), min_size=1, max_size=8)
scalars = st.one_of(st.booleans(), st.integers(-(2**63), 2**63 - 1), st.floats(allow_nan=False), st.text(max_size=12))
values = st.one_of(scalars, st.lists(scalars, max_size=4), st.lists(st.lists(st.integers(), max_size=3), max_size=3))
tables = st.recursive(
    st.dictionaries(keys, values, max_size=4),
    lambda children: st.dictionaries(keys, st.one_of(values, children), max_size=4),
    max_leaves=12,
)


@settings(max_examples=200, deadline=None)
@given(table=tables)
def test_written_toml_reads_back_equal(table):
    assert tomllib.loads(toml_text(table)) == table


def test_header_becomes_comments_and_tables_get_headers():
    text = toml_text({"name": "a", "env": {"num_envs": 8, "sub": {"x": 1.5}}}, header="resolved from\nb.toml")
    assert text.splitlines()[:2] == ["# resolved from", "# b.toml"]
    assert "[env]" in text and "[env.sub]" in text
    assert tomllib.loads(text) == {"name": "a", "env": {"num_envs": 8, "sub": {"x": 1.5}}}
