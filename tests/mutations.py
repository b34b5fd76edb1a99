"""Hypothesis strategies that damage valid recordings the way real files get damaged:
truncation, deleted or duplicated rows and columns, garbage bytes, NaN/inf cells.

Used by every reader's fuzz test: a damaged file must either read into a valid
Demonstration or raise DemonstrationError, never anything else.
"""

from __future__ import annotations

from hypothesis import strategies as st

GARBAGE = [b"\x00", b"\xff\xfe", b"nan", b"inf", b"-inf", b",", b"\n", b"abc", b"1e999", b'"', b"\r\n"]


@st.composite
def damaged_text(draw, text: str) -> bytes:
    """One to three text-level mutations of a CSV-like file, returned as bytes."""
    lines = text.splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["truncate", "drop_row", "dup_row", "drop_col", "dup_col", "cell", "bytes"]))
        if kind == "truncate":
            joined = "".join(lines)
            lines = [joined[: draw(st.integers(0, max(len(joined) - 1, 0)))]]
        elif kind in ("drop_row", "dup_row") and lines:
            i = draw(st.integers(0, len(lines) - 1))
            lines = lines[:i] + lines[i + 1 :] if kind == "drop_row" else lines[: i + 1] + lines[i:]
        elif kind in ("drop_col", "dup_col", "cell") and lines:
            col = draw(st.integers(0, 12))
            value = draw(st.sampled_from(["nan", "inf", "-inf", "", "x", "1e400", "0", "-1"]))
            rows = draw(st.sets(st.integers(0, len(lines) - 1), min_size=1, max_size=len(lines)))
            if kind != "cell":
                rows = set(range(len(lines)))
            new = []
            for i, line in enumerate(lines):
                if i in rows:
                    end = "\n" if line.endswith("\n") else ""
                    cells = line.rstrip("\r\n").split(",")
                    if col < len(cells):
                        if kind == "drop_col":
                            del cells[col]
                        elif kind == "dup_col":
                            cells.insert(col, cells[col])
                        else:
                            cells[col] = value
                    line = ",".join(cells) + end
                new.append(line)
            lines = new
        elif kind == "bytes":
            joined = "".join(lines)
            i = draw(st.integers(0, len(joined)))
            junk = draw(st.sampled_from(GARBAGE)).decode("latin-1")
            lines = [joined[:i] + junk + joined[i:]]
    return "".join(lines).encode("latin-1", errors="replace")


@st.composite
def damaged_bytes(draw, blob: bytes) -> bytes:
    """Truncation, overwritten or inserted garbage bytes in a binary file."""
    data = bytearray(blob)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["truncate", "overwrite", "insert", "flip"]))
        if kind == "truncate":
            data = data[: draw(st.integers(0, max(len(data) - 1, 0)))]
        elif kind == "overwrite" and data:
            i = draw(st.integers(0, len(data) - 1))
            junk = draw(st.binary(min_size=1, max_size=16))
            data[i : i + len(junk)] = junk
        elif kind == "insert":
            i = draw(st.integers(0, len(data)))
            data[i:i] = draw(st.sampled_from(GARBAGE))
        elif kind == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
    return bytes(data)
