"""Precision-recall curves of the duplicate decisions (``keyclone bench dedupe --plot``).

Takes the ``dedupe`` entries of ``library.evaluate.run_figures`` (each method's
``pr_curve``: precision and recall of the skips at every threshold of the sweep) and
writes one PNG: a panel for the people the thresholds were tuned on, one for the people
held out (or one for everybody when nothing was tuned), each method's curve with its
tuned and shipped thresholds marked and the issue's goal (F1 >= 0.85 at precision >=
0.90) shaded. Plain data in, one file out: nothing here reads recordings or opens a library.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..library.evaluate import short_name
from .figures import pyplot, save_figure

GOAL_PRECISION, GOAL_F1 = 0.90, 0.85


def _goal_region(ax) -> None:
    """Shade the recall/precision pairs with F1 >= 0.85 and precision >= 0.90."""
    r = np.linspace(0.01, 1.0, 200)
    # F1 = 2PR/(P+R) >= F  <=>  P >= F R / (2R - F)  (for 2R > F)
    with np.errstate(divide="ignore", invalid="ignore"):
        p_min = np.where(2 * r > GOAL_F1, GOAL_F1 * r / (2 * r - GOAL_F1), np.inf)
    p_min = np.maximum(p_min, GOAL_PRECISION)
    ok = p_min <= 1.0
    ax.fill_between(
        r[ok],
        p_min[ok],
        1.0,
        color="tab:green",
        alpha=0.12,
        lw=0,
        label=f"goal: F1 >= {GOAL_F1}, precision >= {GOAL_PRECISION}",
    )


def plot_dedupe_curves(methods: list[dict], out_png, *, title: str = "") -> Path:
    """One PNG of precision against recall per method, by threshold (see the module docstring)."""
    if not methods:
        raise ValueError("no methods to plot")
    plt = pyplot()
    groups = [g for g in ("train", "held_out") if any(g in c for m in methods for c in m["pr_curve"])] or ["all"]
    labels = {"train": "training people (thresholds tuned here)", "held_out": "held-out people", "all": "every person"}
    fig, axes = plt.subplots(1, len(groups), figsize=(6.4 * len(groups), 5.4), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, g in zip(axes[0], groups):
        _goal_region(ax)
        for k, m in enumerate(methods):
            pts = [(c["threshold"], c[g]["recall"], c[g]["precision"]) for c in m["pr_curve"] if g in c]
            if not pts:
                continue
            th, rec, prec = map(np.asarray, zip(*pts))
            col = colours[k % len(colours)]
            ax.plot(rec, prec, "-", color=col, lw=1.4, label=short_name(m["method"])[:50])
            for t, marker, what in (
                (m.get("threshold_tuned_on_s01_s03"), "o", "tuned"),
                (m["at_shipped_threshold"]["threshold"], "s", "shipped"),
            ):
                if t is None:
                    continue
                i = int(np.argmin(np.abs(th - t)))
                if abs(th[i] - t) < 1e-9:
                    ax.plot(rec[i], prec[i], marker, color=col, ms=7, mfc="none" if what == "shipped" else col)
        ax.set_xlim(0, 1)
        ax.set_ylim(0.3, 1.01)
        ax.set_xlabel("recall of the skips (repetitions found)")
        ax.set_ylabel("precision of the skips (a false skip loses an action)")
        ax.set_title(labels[g], fontsize=10)
        ax.grid(alpha=0.3)
    axes[0][-1].plot([], [], "ko", label="tuned threshold")
    axes[0][-1].plot([], [], "ks", mfc="none", label="shipped threshold (filled when it is the tuned one)")
    axes[0][-1].legend(fontsize=7, loc="lower left")
    fig.suptitle(title or "Duplicate decisions: precision against recall as the threshold moves", fontsize=11)
    return save_figure(fig, out_png)
