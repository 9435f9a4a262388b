"""CSV tables, written atomically (a reader never sees half a table)."""

from __future__ import annotations

import csv
import io
import math

from .. import atomic

__all__ = ["write_csv", "csv_text"]


def _cell(v, digits):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return f"{v:.{digits}g}"
    if hasattr(v, "item"):          # numpy scalar
        return _cell(v.item(), digits)
    return str(v)


def csv_text(rows, columns, digits=6):
    """CSV text of dict rows; `columns` fixes the order (missing keys are empty cells)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c), digits) for c in columns])
    return out.getvalue()


def write_csv(path, rows, columns, digits=6):
    """Write dict rows as CSV atomically; returns the path."""
    return atomic.write_text(path, csv_text(rows, columns, digits))
