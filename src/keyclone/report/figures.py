"""The demo report's figures (paper Figures 3, 4, 7 and 12, an overview of the actions, a stored action): each
function takes plain arrays (counts in ``JOINT_NAMES`` order, seconds) and writes one PNG. It never runs a
detector, opens a library, imports a backend or opens a socket."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..kinematics.joints import DEG_PER_COUNT, JOINTS, N_JOINTS

_DPI = 90


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, out_png: str | Path) -> Path:
    """Write ``fig`` as a PNG (its folder made) and close it."""
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=_DPI, bbox_inches="tight")
    pyplot().close(fig)
    return out


def _joint_axes(plt, title: str, rows: int = 2, cols: int = 3, height: float = 5.6):
    fig, axes = plt.subplots(rows, cols, figsize=(13, height), sharex=True)
    fig.suptitle(title, fontsize=12)
    return fig, np.asarray(axes).reshape(-1)


def plot_actions_overview(actions: list[tuple[str, np.ndarray, np.ndarray, str]], out_png, *, title: str = "") -> Path:
    """One panel per action ``(name, times_s (N,), counts (N, 6), verdict text)``: its six joint angles over time."""
    from ..kinematics.joints import counts_to_angles

    plt = pyplot()
    n = max(1, len(actions))
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(13, 3.2 * rows), sharey=True, squeeze=False)
    fig.subplots_adjust(hspace=0.45)
    fig.suptitle(title, fontsize=12)
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
    for k, (name, t, c, verdict) in enumerate(actions):
        ax = axes[k // cols, k % cols]
        a = counts_to_angles(np.asarray(c))
        tt = np.asarray(t, dtype=np.float64)
        for j in range(N_JOINTS):
            ax.plot(tt - tt[0], a[:, j], color=colors[j], lw=1.0, label=JOINTS[j].paper_name)
        ax.set_title(f"Action {name}: {verdict}", fontsize=10)
        ax.set_xlabel("time (s)", fontsize=8)
        ax.set_ylabel("joint angle (deg)", fontsize=8)
        ax.grid(alpha=0.3)
    for k in range(len(actions), rows * cols):
        axes[k // cols, k % cols].set_axis_off()
    h, lb = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lb, loc="lower center", ncol=N_JOINTS, fontsize=8, bbox_to_anchor=(0.5, -0.03))
    return save_figure(fig, out_png)


def plot_clustering(counts, times_s, kp_counts, kp_t_s, clustered_counts, out_png, *, title: str = "") -> Path:
    """Figure 12: the key poses ``kp_counts`` (K, 6) at ``kp_t_s`` as the library replays them and
    ``clustered_counts`` (K, 6), each replaced by its group's centroid (what group IDs alone would replay)."""
    plt = pyplot()
    c = np.asarray(counts, dtype=np.float64)
    t = np.asarray(times_s, dtype=np.float64)
    kc = np.asarray(kp_counts, dtype=np.float64).reshape(-1, N_JOINTS)
    kt = np.asarray(kp_t_s, dtype=np.float64).reshape(-1)
    cc = np.asarray(clustered_counts, dtype=np.float64).reshape(-1, N_JOINTS)
    fig, axes = _joint_axes(plt, title)
    for j, ax in enumerate(axes[:N_JOINTS]):
        ax.plot(t - t[0], c[:, j], color="0.8", lw=2.5, label="demonstration (every frame)")
        ax.plot(kt, kc[:, j], "-o", color="tab:blue", ms=3, lw=0.9, label="key poses, without clustering")
        if len(cc):
            ax.plot(kt, cc[:, j], "--s", color="tab:red", ms=3, lw=0.9, label="with clustering (group centroids)")
        ax.set_title(JOINTS[j].paper_name, fontsize=10)
        ax.set_ylabel("motor counts")
        ax.grid(alpha=0.3)
    for ax in axes[3:]:
        ax.set_xlabel("time (s)")
    axes[0].legend(fontsize=7, loc="best")
    return save_figure(fig, out_png)


def plot_groups(
    keyposes_counts, group_ids, centroids_counts, out_png, *, tolerance_deg: float, title: str = ""
) -> Path:
    """Figure 3: the stored key poses on the two main directions of joint space (PCA) coloured by group, with
    the centroids; beside it their clustering tree (complete linkage on the largest joint difference), cut at
    the codebook tolerance."""
    from scipy.cluster.hierarchy import dendrogram, linkage

    plt = pyplot()
    kp = np.asarray(keyposes_counts, dtype=np.float64).reshape(-1, N_JOINTS)
    gid = np.asarray(group_ids, dtype=np.int64).reshape(-1)
    cen = np.asarray(centroids_counts, dtype=np.float64).reshape(-1, N_JOINTS)
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(13, 5.0), gridspec_kw={"width_ratios": [1, 1.4]})
    fig.suptitle(title, fontsize=12)
    pts = np.vstack([kp, cen]) if len(cen) else kp
    if len(pts) >= 2:
        mu = (pts * DEG_PER_COUNT).mean(axis=0)
        basis = np.linalg.svd(pts * DEG_PER_COUNT - mu, full_matrices=False)[2][:2]  # the two main directions
        p_kp = (kp * DEG_PER_COUNT - mu) @ basis.T
        a0.scatter(p_kp[:, 0], p_kp[:, 1], c=gid % 20, cmap="tab20", s=14, alpha=0.75, label="key poses")
        if len(cen):
            p_c = (cen * DEG_PER_COUNT - mu) @ basis.T
            a0.scatter(p_c[:, 0], p_c[:, 1], c="red", s=22, marker="o", edgecolors="k", lw=0.4, label="group centroids")
    a0.set_xlabel("1st main direction (deg)")
    a0.set_ylabel("2nd main direction (deg)")
    a0.set_title(
        f"{len(kp)} stored key poses use {len(np.unique(gid)) if len(gid) else 0} of the {len(cen)} groups", fontsize=10
    )
    a0.legend(fontsize=8)
    a0.grid(alpha=0.3)
    if len(kp) >= 2:
        z = linkage(kp * DEG_PER_COUNT, method="complete", metric="chebyshev")
        a1.axhline(float(tolerance_deg), color="red", ls="--", lw=0.8)
        many = len(kp) > 60
        dendrogram(
            z,
            ax=a1,
            truncate_mode="lastp" if many else None,
            p=60,
            no_labels=True,
            above_threshold_color="0.6",
            color_threshold=float(tolerance_deg),
        )
        a1.set_ylabel("largest joint difference (deg)")
        a1.set_xlabel("key poses" + (" (small branches folded)" if many else ""))
        a1.set_title(f"agglomerative clustering of the key poses; cut at {tolerance_deg:g} deg (red)", fontsize=10)
    else:
        a1.text(0.5, 0.5, "fewer than two key poses: no tree to draw", ha="center", va="center")
        a1.set_axis_off()
    return save_figure(fig, out_png)


def plot_replay(runs: dict, out_png, *, reference: tuple, title: str = "") -> Path:
    """Figures 4 and 7: one row per run (label -> ``t_s`` (M,), ``goal_counts`` (M, 6) or None,
    ``measured_counts`` (M, 6), ``standstill_t_s``), one column per joint; ``reference`` = (times_s, counts)."""
    plt = pyplot()
    labels = list(runs)
    rows = max(1, len(labels))
    fig, axes = plt.subplots(rows, N_JOINTS, figsize=(16, 2.9 * rows), sharex=True, squeeze=False)
    fig.suptitle(title, fontsize=12)
    for r, label in enumerate(labels):
        run = runs[label]
        t = np.asarray(run["t_s"], dtype=np.float64)
        meas = np.asarray(run["measured_counts"], dtype=np.float64).reshape(-1, N_JOINTS)
        goal = run.get("goal_counts")
        goal = None if goal is None else np.asarray(goal, dtype=np.float64).reshape(-1, N_JOINTS)
        stills = np.asarray(run.get("standstill_t_s", []), dtype=np.float64).reshape(-1)
        for j in range(N_JOINTS):
            ax = axes[r, j]
            ax.plot(reference[0], np.asarray(reference[1])[:, j], color="0.82", lw=2.5, label="demonstration")
            if goal is not None:
                ax.step(t, goal[:, j], where="post", color="tab:orange", lw=0.8, label="commanded goal")
            ax.plot(t, meas[:, j], color="tab:blue", lw=1.1, label="measured")
            if len(stills):
                idx = np.clip(np.searchsorted(t, stills), 0, len(t) - 1)
                ax.plot(stills, meas[idx, j], "x", color="red", ms=5, label="standstill")
            if r == 0:
                ax.set_title(JOINTS[j].paper_name, fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{label}\ncounts", fontsize=9)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            if r == rows - 1:
                ax.set_xlabel("time (s)", fontsize=8)
    seen = {}
    for r in range(rows):
        h, lb = axes[r, 0].get_legend_handles_labels()
        seen.update(zip(lb, h))
    fig.legend(
        list(seen.values()), list(seen), loc="lower center", ncol=len(seen), fontsize=8, bbox_to_anchor=(0.5, -0.02)
    )
    return save_figure(fig, out_png)


def plot_stored_action(
    kp_t_s, kp_counts, out_png, *, reference: tuple[np.ndarray, np.ndarray] | None = None, title: str = ""
) -> Path:
    """A stored action as a replay commands it: per joint, its key poses linear in time (dots at the
    key poses), over ``reference`` ``(times_s, counts)`` (the recording it came from) when given."""
    from ..kinematics.joints import counts_to_angles

    kt = np.asarray(kp_t_s, dtype=np.float64)
    ka = counts_to_angles(np.asarray(kp_counts))
    if reference is not None:
        rt, rc = np.asarray(reference[0], dtype=np.float64), counts_to_angles(np.asarray(reference[1]))
    plt = pyplot()
    fig, axes = _joint_axes(plt, title)
    for j, ax in enumerate(axes):
        if reference is not None:
            ax.plot(rt - rt[0], rc[:, j], color="0.6", lw=1.0, label="recording")
        ax.plot(kt, ka[:, j], "-", color="tab:blue", lw=1.2, label="stored (what a replay commands)")
        ax.plot(kt, ka[:, j], "o", color="tab:blue", ms=3, label="key poses")
        ax.set_title(JOINTS[j].name, fontsize=9)
        ax.grid(alpha=0.3)
        if j >= 3:
            ax.set_xlabel("time from the action's start (s)", fontsize=8)
        if j % 3 == 0:
            ax.set_ylabel("angle (deg)", fontsize=8)
    axes[0].legend(fontsize=7, loc="best")
    return save_figure(fig, out_png)
