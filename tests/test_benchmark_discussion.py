"""The hand-written discussion: included as it stands, and flagged once the tables it was written for change."""

from __future__ import annotations

import pytest

from multipark.benchmark.discussion import discussion_section, read_stamp, stamp_line
from multipark.benchmark.spec import load_spec
from multipark.benchmark.tables import Block, Table
from multipark.io.errors import InputError


def table(tid: str, cell: str) -> Table:
    return Table(id=tid, title="t", blocks=[Block(None, ["method", "success"], [["A", cell]], [{"label": "A"}])])


def test_a_discussion_written_for_the_tables_is_included_without_a_warning(tmp_path):
    tables = {"I": table("I", "80.0"), "III": table("III", "0.12")}
    f = tmp_path / "d.md"
    f.write_text(stamp_line(tables) + "\nOnlyReg leads here because ...\n")
    text = "\n".join(discussion_section(str(f), tables))
    assert "OnlyReg leads here because" in text and "changed" not in text and "<!--" not in text


def test_a_changed_table_is_named_and_the_new_stamp_given(tmp_path):
    old = {"I": table("I", "80.0"), "III": table("III", "0.12")}
    f = tmp_path / "d.md"
    f.write_text(stamp_line(old) + "\nbody\n")
    new = {"I": table("I", "81.5"), "III": table("III", "0.12")}
    text = "\n".join(discussion_section(str(f), new))
    assert "Tables I changed" in text and stamp_line(new) in text and "body" in text
    assert set(read_stamp(stamp_line(new))) == {"I", "III"} and read_stamp("plain text") is None


def test_an_unstamped_or_missing_file_says_so(tmp_path):
    tables = {"I": table("I", "80.0")}
    f = tmp_path / "d.md"
    f.write_text("just text\n")
    assert "does not say which tables" in "\n".join(discussion_section(str(f), tables))
    assert "Not written yet" in "\n".join(discussion_section(str(tmp_path / "none.md"), tables))
    assert discussion_section(None, tables) == []


def test_the_spec_refuses_a_discussion_that_is_not_a_path(tmp_path):
    spec = tmp_path / "b.yaml"
    spec.write_text("discussion: 3\nruns: {a: {base: multipark_cpu}}\ntables: {I: {rows: {A: a}}}\n")
    with pytest.raises(InputError, match="discussion"):
        load_spec(spec)


def test_the_shipped_spec_names_a_stamped_discussion_of_its_own_tables():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = load_spec(root / "multipark" / "configs" / "benchmark_cpu.yaml")
    text = (root / spec.discussion).read_text(encoding="utf-8")
    stamp = read_stamp(text.partition("\n")[0])
    assert stamp and set(stamp) <= set(spec.tables)


def test_the_section_opens_with_its_heading_and_ends_with_the_text(tmp_path):
    tables = {"I": table("I", "80.0")}
    f = tmp_path / "d.md"
    f.write_text(stamp_line(tables) + "\nwhy\n")
    lines = discussion_section(str(f), tables)
    assert lines[0] == "## Against the paper" and lines[-2] == "why"
    assert read_stamp("<!-- written for tables: -->") is None  # an empty stamp checks nothing: not a stamp
