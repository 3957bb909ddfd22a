"""The hand-written discussion of the results against the paper's, and whether it was written for these tables.

The comparison of our orderings with the paper's is generated (:func:`multipark.benchmark.tables.ordering_note`);
why they differ is not: a person reads the tables and writes it down in the spec's ``discussion`` file, a
Markdown file that ``results.md`` includes as it stands. Its first line records the tables it was written
for, as a fingerprint of each table's Markdown::

    <!-- written for tables: I=3f9a0c12d4 III=77b1e0a9c3 -->

When a table changes (a run finished, a plan was redone), its fingerprint changes with it, and the report says
above the text which tables it no longer matches and gives the line to write once the text is brought up to
date. A table the stamp does not name is not checked: the text need not discuss every table.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

from multipark.benchmark.tables import Table

_STAMP = re.compile(r"^<!--\s*written for tables:(?P<body>.*?)-->\s*$")


def fingerprint(table: Table) -> str:
    """10 hex digits of the SHA-256 of ``table``'s Markdown (its title, cells and notes: a pending cell is "–")."""
    return hashlib.sha256(table.markdown().encode("utf-8")).hexdigest()[:10]


def stamp_line(tables: dict[str, Table]) -> str:
    """The first line a discussion written for ``tables`` (as they stand) carries."""
    return "<!-- written for tables: " + " ".join(f"{tid}={fingerprint(t)}" for tid, t in tables.items()) + " -->"


def read_stamp(line: str) -> dict[str, str] | None:
    """``table id -> fingerprint`` of a stamp line, or ``None`` when ``line`` is not one (or names no table)."""
    m = _STAMP.match(line.strip())
    if m is None:
        return None
    return dict(part.split("=", 1) for part in m.group("body").split() if "=" in part) or None


def discussion_section(path: str | None, tables: dict[str, Table]) -> list[str]:
    """The lines of ``results.md``'s discussion section (none when the spec names no file)."""
    if path is None:
        return []
    lines = ["## Against the paper", ""]
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        return lines + [f"Not written yet (`{path}` is missing). Its first line: `{stamp_line(tables)}`.", ""]
    except (OSError, UnicodeDecodeError) as e:
        return lines + [f"`{path}` cannot be read ({e}).", ""]
    first, _, body = text.partition("\n")
    written = read_stamp(first)
    if written is None:
        body = text
        lines += [f"Hand-written in `{path}`, which does not say which tables it was written for (its first line "
                  f"should be `{stamp_line(tables)}`): its figures may not be the tables' above.", ""]
    else:
        gone = [tid for tid in written if tid not in tables]
        changed = [tid for tid, fp in written.items() if tid in tables and fingerprint(tables[tid]) != fp]
        if gone or changed:
            now = {t: tables[t] for t in written if t in tables} or tables
            lines += [f"Hand-written in `{path}`. "
                      + (f"**Tables {', '.join(changed)} changed since it was written**" if changed else "")
                      + ("; " if changed and gone else "")
                      + (f"**Tables {', '.join(gone)} are no longer in the report**" if gone else "")
                      + ": where the text quotes them, trust the tables. Once the text is brought up to date, its "
                      f"first line: `{stamp_line(now)}`.", ""]
        else:
            lines += [f"Hand-written in `{path}`, for the tables as they stand above "
                      f"(Tables {', '.join(written)}).", ""]
    return lines + [body.strip(), ""]
