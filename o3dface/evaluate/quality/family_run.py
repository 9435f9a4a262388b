"""`o3dface evaluate quality --family NAME|all`: every method against the nearest-control
baseline with the same controls, per family and overall, 38 and dense, and the
leave-one-family-out choice of the default (o3dface.evaluate.quality.families).

Error: |deformed - true| per vertex over the whole mesh, mm; per frame its mean and 95th
percentile; a table cell is the mean over the family's frames (cases x expressions).
Leave-one-family-out: for each family F, the method with the lowest mean over the other
families (and both control sets) of err_mean / err_mean(nearest) is chosen without F, and
scored on F. A method that a family's mesh refuses (DeformError) is '-' there and cannot be
chosen.
"""

from __future__ import annotations

import numpy as np

from .families import DENSE, FAMILIES, FamilyMissing, load_family
from .metrics import NearestControl
from .run import METHODS

__all__ = ["family_rows", "family_table", "lofo_table", "run_families"]

CONTROL_SETS = ("38", "dense")


def _methods():
    from ...deform import DEFAULT

    rows = [(label, name, opts) for label, name, opts in METHODS]
    rows.append(("DEFAULT", DEFAULT[0], dict(DEFAULT[1])))
    return rows


def family_rows(case, methods=None, log=None):
    """[{family, case, controls, method, expression, err_mean, err_p95}] for one FamilyCase,
    and {(controls, label): reason} of the refusals."""
    from ...deform import DeformError, make_deformer
    from .topology import dense_controls

    rows, refused = [], {}
    sets = {"38": (case.controls, None)}
    k = min(DENSE["tracked"] if len(case.V) <= 1000 else DENSE.get(case.family, 468), len(case.V) // 3)
    try:
        sets["dense"] = dense_controls(case.V, case.F, case.controls, k=k)
    except ValueError as exc:
        refused[("dense", "*")] = str(exc)
    for cs, (c, names) in sets.items():
        built = []
        for label, name, opts in _methods():
            if methods and label not in methods and name not in methods:
                continue
            kw = dict(opts)
            if names is not None:
                kw.setdefault("control_names", names)
            try:
                built.append((label, make_deformer(name, case.V, case.F, c, **kw)))
            except DeformError as exc:
                refused[(cs, label)] = str(exc)
        built.append(("nearest", NearestControl(case.V, case.F, c)))
        for expr, truth in case.shapes.items():
            D = truth[c] - case.V[c]
            for label, d in built:
                e = np.linalg.norm(d(D) - truth, axis=1)
                rows.append({"family": case.family, "case": case.name, "controls": cs, "method": label,
                             "expression": expr, "err_mean": float(e.mean()), "err_p95": float(np.percentile(e, 95))})
        if log:
            log(f"  {case.name} {cs}: {len(built)} methods x {len(case.shapes)} expressions")
    return rows, refused


def _cell(rows, family, cs, method):
    sel = [r for r in rows if (family is None or r["family"] == family) and r["controls"] == cs
           and r["method"] == method]
    if not sel:
        return None
    return float(np.mean([r["err_mean"] for r in sel])), float(np.mean([r["err_p95"] for r in sel]))


def family_table(rows, families):
    """Text: a row per method, per family (and overall) and control set 'mean/p95'; '*' marks
    a cell that does not beat the nearest-control baseline's mean; overall is '-' for a method
    refused on some family."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    cols = [(f, cs) for f in list(families) + [None] for cs in CONTROL_SETS]
    w = max(len(m) for m in methods)
    head = f"{'method':<{w}} " + " ".join(f"{(f or 'overall') + ' ' + cs:>14}" for f, cs in cols)
    lines = [head, "-" * len(head)]
    for m in methods:
        cells = []
        for f, cs in cols:
            v, base = _cell(rows, f, cs, m), _cell(rows, f, cs, "nearest")
            if f is None and any(_cell(rows, g, cs, m) is None for g in families):
                v = None            # overall only where it ran on every family (as in the choice)
            if v is None:
                cells.append(f"{'-':>14}")
            else:
                mark = "*" if m != "nearest" and base is not None and v[0] >= base[0] else " "
                cells.append(f"{v[0]:5.2f}/{v[1]:5.2f}{mark}".rjust(14))
        lines.append(f"{m:<{w}} " + " ".join(cells))
    return "\n".join(lines)


def _score(rows, families, method):
    """Mean over families x control sets of err_mean / nearest's; None if refused anywhere."""
    rel = []
    for f in families:
        for cs in CONTROL_SETS:
            v, base = _cell(rows, f, cs, method), _cell(rows, f, cs, "nearest")
            if base is None:
                continue
            if v is None:
                return None
            rel.append(v[0] / base[0])
    return float(np.mean(rel)) if rel else None


def choose(rows, families):
    """The method with the lowest score over `families` (see _score), or None."""
    methods = [m for m in dict.fromkeys(r["method"] for r in rows) if m not in ("nearest", "DEFAULT")]
    scored = [(s, m) for m in methods if (s := _score(rows, families, m)) is not None]
    return min(scored)[1] if scored else None


def lofo_table(rows, families):
    """Text: per held-out family F the method chosen without F and its mean/p95 on F against
    nearest's, 38 and dense; then the choice over every family."""
    lines = [f"{'held out':<10} {'chosen without it':<36} " + " ".join(f"{cs + ' chosen / nearest':>26}" for cs in CONTROL_SETS)]
    lines.append("-" * len(lines[0]))
    for f in families:
        m = choose(rows, [g for g in families if g != f])
        cells = []
        for cs in CONTROL_SETS:
            v, base = _cell(rows, f, cs, m) if m else None, _cell(rows, f, cs, "nearest")
            cells.append(f"{'-':>26}" if v is None or base is None else
                         f"{v[0]:5.2f}/{v[1]:5.2f} vs {base[0]:5.2f}/{base[1]:5.2f}".rjust(26))
        lines.append(f"{f:<10} {str(m):<36} " + " ".join(cells))
    lines.append(f"chosen on every family: {choose(rows, families)}")
    return "\n".join(lines)


def run_families(names, shared=None, methods=None, identities=None, log=None):
    """(rows, refused, families run, skipped lines) over the named families ('all' = FAMILIES)."""
    from .families import ICT_IDENTITIES

    names = list(FAMILIES) if "all" in names else list(dict.fromkeys(names))
    rows, refused, ran, skipped = [], {}, [], []
    for name in names:
        try:
            cases = load_family(name, shared, log, ICT_IDENTITIES if identities is None else identities)
        except FamilyMissing as exc:
            skipped.append(str(exc))
            continue
        ran.append(name)
        for case in cases:
            r, ref = family_rows(case, methods, log)
            rows += r
            refused.update({(name,) + k: v for k, v in ref.items()})
    return rows, refused, ran, skipped
