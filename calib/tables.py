"""The one table of kinectnet's reports: a title, a header, rows of text cells and a note, printed
for a terminal (:meth:`Table.text`) or as Markdown (:meth:`Table.markdown`), and the one number
format (:func:`num`) its cells are written with.

``kinectnet calibrate internal`` and ``kinectnet demo`` print Tables 1 and 2 through it, so the
same number reads the same in both.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

__all__ = ["MISSING", "num", "Table"]

#: What a cell shows for a value that could not be measured (None or NaN).
MISSING = "—"
#: A cell that starts with a number ("590.12", "-0.3 %", "1.2 (+0.03)") or shows none.
_NUMERIC = re.compile(r"[+-]?(\d|\.\d).*|" + MISSING + "|")


def num(v, digits: int = 1, sign: bool = False) -> str:
    """``v`` with ``digits`` decimals (``sign``: always with its sign); :data:`MISSING` for
    None, NaN or inf; a value that rounds to zero is written without a minus (not ``-0.00``)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return MISSING
    v = float(v)
    if round(v, digits) == 0:
        v = 0.0
    return f"{v:+.{digits}f}" if sign else f"{v:.{digits}f}"


def _numeric(cell: str) -> bool:
    return bool(_NUMERIC.fullmatch(cell))


@dataclass
class Table:
    """Rows of text cells under a header; columns whose cells all start with a number are
    right-aligned (header included), the others left-aligned, the first always left."""

    title: str
    header: list[str]
    rows: list[list[str]] = field(default_factory=list)
    note: str = ""

    def _left(self) -> list[bool]:
        cols = list(zip(*([self.header] + self.rows)))
        return [i == 0 or not all(_numeric(x) for x in c[1:]) for i, c in enumerate(cols)]

    def text(self, rule: bool = False) -> list[str]:
        """The table for a terminal: the title, the header (``rule``: underlined), the rows,
        the note in brackets."""
        cols = list(zip(*([self.header] + self.rows)))
        widths = [max(len(x) for x in c) for c in cols]
        left = self._left()

        def line(cells):
            return "  ".join(c.ljust(w) if lft else c.rjust(w) for c, w, lft in zip(cells, widths, left)).rstrip()
        out = ([self.title] if self.title else []) + [line(self.header)]
        if rule:
            out.append("  ".join("-" * w for w in widths))
        out += [line(r) for r in self.rows]
        if self.note:
            out.append(f"({self.note})")
        return out

    def markdown(self) -> list[str]:
        """The table as Markdown: the title in bold, numbers' columns right-aligned, the note in
        italics."""
        def esc(c):
            return c.replace("|", "\\|").strip() or " "
        left = self._left()
        out = ([f"**{self.title}**", ""] if self.title else []) + [
            "| " + " | ".join(esc(h) for h in self.header) + " |",
            "|" + "|".join("---" if lft else "---:" for lft in left) + "|"]
        out += ["| " + " | ".join(esc(c) for c in r) + " |" for r in self.rows]
        if self.note:
            out += ["", f"_{self.note}_"]
        return out
