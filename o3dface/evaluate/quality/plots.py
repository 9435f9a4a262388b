"""Pictures of the evaluation: heat maps of per-vertex error and bars per expression."""

from __future__ import annotations

import numpy as np

from .run import BASELINES



def _shade(V, F):
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-20)
    light = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    return 0.35 + 0.65 * np.clip(fn @ light, 0, 1)


def draw_heat(ax, V, F, values, norm, cmap):
    """Frontal (x, y) view of (V, F) coloured by per-vertex `values`, Lambert-shaded."""
    from matplotlib.collections import PolyCollection

    F = np.asarray(F, np.int64)
    order = np.argsort(V[F].mean(axis=1)[:, 2])      # far first: painter's algorithm
    Fo = F[order]
    face_val = np.asarray(values)[Fo].mean(axis=1)
    rgba = cmap(norm(face_val))
    rgba[:, :3] *= _shade(V, Fo)[:, None]
    ax.add_collection(PolyCollection(V[Fo][:, :, :2], facecolors=rgba, edgecolors="none", antialiased=False))
    ax.set_xlim(V[:, 0].min(), V[:, 0].max())
    ax.set_ylim(V[:, 1].min(), V[:, 1].max())
    ax.set_aspect("equal")
    ax.axis("off")


def save_figure(fig, path, dpi=100):
    from ... import atomic

    with atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")


def plot_heatmaps(path, geo, case, errors, methods, vmax=None):
    """PNG: rows = methods, columns = frames; target coloured by per-vertex error (mm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    E = {m: errors[(case.target, case.source, m)] for m in methods}
    labels = list(dict.fromkeys(case.labels))
    pick = []
    for lab in labels:
        hits = [i for i, x in enumerate(case.labels) if x == lab]
        pick.append(hits[len(hits) // 2])
    vmax = vmax or float(np.percentile(np.concatenate([e.ravel() for e in E.values()]), 99))
    norm, cmap = Normalize(0, max(vmax, 1e-6)), plt.get_cmap("inferno")
    nr, nc = len(methods), len(pick)
    fig, axes = plt.subplots(nr, nc, figsize=(1.45 * nc + 0.9, 1.75 * nr + 0.6), squeeze=False)
    for i, m in enumerate(methods):
        for j, k in enumerate(pick):
            ax = axes[i, j]
            draw_heat(ax, case.V_true[k], geo.F, E[m][k], norm, cmap)
            ax.set_title(f"{case.labels[k]}  {E[m][k].mean():.2f}", fontsize=7)
        axes[i, 0].text(-0.08, 0.5, m, transform=axes[i, 0].transAxes, rotation=90, ha="right",
                        va="center", fontsize=7)
    fig.suptitle(f"{case.target}, {case.source}: per-vertex error (mm) on the true shape; title = mean",
                 fontsize=9, y=0.995)
    fig.subplots_adjust(left=0.06, right=0.9, top=1 - 0.45 / fig.get_figheight(), bottom=0.01, wspace=0.02, hspace=0.18)
    cax = fig.add_axes([0.92, 0.2, 0.015, 0.6])
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), cax=cax, label="mm")
    save_figure(fig, path)
    plt.close(fig)


def plot_bars(path, rows, target, methods, sources):
    """PNG: one panel per method; mean error per frame (expression), one bar per source."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sel = [r for r in rows if r["target"] == target and r["region"] == "all"]
    frames = list(dict.fromkeys(r["expression"] for r in sel))
    ymax = max([r["err_mean"] for r in sel if r["method"] in methods] + [1e-6]) * 1.1
    nc = 3
    nr = -(-len(methods) // nc)
    fig, axes = plt.subplots(nr, nc, figsize=(4.2 * nc, 2.6 * nr), squeeze=False, sharey=True)
    width = 0.8 / max(1, len(sources))
    x = np.arange(len(frames))
    for ax, m in zip(axes.ravel(), methods):
        for k, s in enumerate(sources):
            val = {}
            for r in sel:
                if r["method"] == m and r["source"] == s:
                    val.setdefault(r["expression"], []).append(r["err_mean"])
            ax.bar(x + (k - (len(sources) - 1) / 2) * width, [np.mean(val[f]) if f in val else np.nan for f in frames],
                   width, label=s)
        base = [r["err_mean"] for r in sel if r["method"] == "nearest" and r["source"] == sources[0]]
        if base and m not in BASELINES:
            ax.axhline(np.median(base), color="k", ls="--", lw=0.8, label=f"nearest ({sources[0]}), median")
        ax.set_title(m, fontsize=9)
        ax.set_xticks(x, frames, rotation=30, fontsize=7)
        ax.set_ylim(0, ymax)
        ax.set_ylabel("mean error (mm)", fontsize=8)
    for ax in axes.ravel()[len(methods):]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{target}: mean per-vertex error per expression", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)

