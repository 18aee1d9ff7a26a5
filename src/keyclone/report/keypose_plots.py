"""Figures 9-11 of the paper for one recording: per joint, the original counts against the motion rebuilt from
the key poses. matplotlib's Agg canvas without pyplot's global state, so any thread may call it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..keypose.error import per_joint_error_deg, reconstruct
from ..kinematics.joints import JOINTS


def plot_keyposes(
    counts: np.ndarray,
    times_s: np.ndarray,
    keypose_indices,
    out_png: str | Path,
    title: str = "",
    score: np.ndarray | None = None,
    score_label: str = "dissimilarity",
    dpi: int = 110,
) -> Path:
    """Draw the six joints of ``counts`` (frames, 6) with the key poses marked (and, with ``score``, a top
    panel of it) to ``out_png``; returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    c = np.asarray(counts, dtype=np.float64)
    t = np.asarray(times_s, dtype=np.float64)
    idx = np.asarray(keypose_indices, dtype=np.int64)
    rec = reconstruct(c, t, idx)
    per_joint = per_joint_error_deg(c, t, idx)
    n_rows = 3 + (1 if score is not None else 0)
    fig = Figure(figsize=(12, 2.6 * n_rows), layout="constrained")
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(n_rows, 2)
    row0 = 0
    if score is not None:
        ax = fig.add_subplot(gs[0, :])
        ax.plot(t, score, color="tab:purple", lw=1.0)
        ax.plot(t[idx], np.asarray(score)[idx], "o", ms=3.5, color="tab:red")
        ax.set_ylabel(score_label)
        ax.set_title("(a) " + score_label, loc="left", fontsize=9)
        ax.grid(alpha=0.3)
        row0 = 1
    letters = "abcdefgh"[row0:]
    for j, joint in enumerate(JOINTS):
        ax = fig.add_subplot(gs[row0 + j // 2, j % 2])
        ax.plot(t, c[:, j], color="0.25", lw=1.2, label="original")
        ax.plot(t, rec[:, j], color="tab:orange", lw=1.0, ls="--", label="from key poses")
        ax.plot(t[idx], c[idx, j], "o", ms=3.5, color="tab:red", label="key pose")
        ax.set_title(f"({letters[j]}) {joint.paper_name}  error {per_joint[j]:.2f} deg", loc="left", fontsize=9)
        ax.set_ylabel("motor counts")
        ax.grid(alpha=0.3)
        if j // 2 == 2:
            ax.set_xlabel("time (s)")
        if j == 0:
            ax.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=11)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out
