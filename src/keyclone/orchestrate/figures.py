"""Which figures and tables a demo run gets, from what ``orchestrate.demo`` collected. Reads the library only."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..kinematics.joints import DEG_PER_COUNT, JOINTS, N_JOINTS
from .base import ActionData, DemoConfig, Progress

DETECTORS_COMPARED = (  # (figure number, algorithm, what it is); 0 = not a paper figure
    (9, "condition", "the condition detector (speed / direction change, ref. [17])"),
    (10, "original", "the original dissimilarity detector (equation 1, ref. [18])"),
    (11, "revised", "the paper's revised dissimilarity detector (equation 2)"),
    (0, "keyclone", "keyclone's own streaming detector (what the PC side sends)"),
)


def stored_action(lib, action_id) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(key-pose counts (K,6), times (K,), group ids (K,)) of a stored action: what a replay commands."""
    sa = lib.get(action_id)
    return np.asarray(sa.keyposes_counts), np.asarray(sa.keyposes_t_s), np.asarray(sa.group_ids)


def _verdict_text(a: ActionData, names_by_id: dict) -> str:
    ev = a.event or {}
    d = ev.get("decision")
    if d == "duplicate":
        return f"recognised as {names_by_id.get(ev.get('matched_id'), ev.get('matched_id'))} (similarity {ev.get('similarity'):.2f})"
    return f"stored (new), {ev.get('keyposes')} key poses" if d == "stored" else f"{d}: {ev.get('reason', '')}"


def keypose_comparison(act: ActionData, count: int) -> list[tuple]:
    """``[(figure number, algorithm, description, KeyPoses)]``: the detectors of Figures 9-11 (and keyclone's)
    on one action at ``count`` key poses (Table 3 compares at equal counts; 0 = each detector's default)."""
    from ..keypose import detect

    out = []
    for fig_no, algo, what in DETECTORS_COMPARED:
        try:
            kps = detect(act.counts, act.times_s, algorithm=algo, **({"count": count} if count >= 2 else {}))
        except (KeyError, ValueError, InputError):
            continue  # a detector that cannot reach the count
        out.append((fig_no, algo, what, kps))
    return out


def make_figures(
    fig_dir, actions: list[ActionData], lib, replays: dict, a0: ActionData, comparison, progress: Progress
) -> list:
    """The report's figures of the replayed action ``a0`` (``report.html.Figure`` list)."""
    from ..keypose import get_detector
    from ..report import figures as F
    from ..report.html import Figure
    from ..report.keypose_plots import plot_keyposes

    figs = []
    progress.step("figures: the demonstrations")
    names_by_id = {a.event.get("action_id"): a.name for a in actions if a.event.get("decision") == "stored"}
    p = F.plot_actions_overview(
        [(a.name, a.times_s, a.counts, _verdict_text(a, names_by_id)) for a in actions],
        fig_dir / "actions.png",
        title="The demonstrations, as six robot joint angles",
    )
    figs.append(
        Figure(
            "actions",
            "The actions the robot was shown",
            p,
            "Each panel is one demonstration turned into the robot's six joint angles (0 = arm hanging "
            "down). The title says what the robot decided: a new action is stored; one it already knows "
            "is recognised and not stored again.",
        )
    )
    progress.step("figures: key poses per joint (Figures 9-11)")
    for fig_no, algo, what, kps in comparison:
        n, err = len(kps.indices), kps.error_deg
        score = get_detector(algo).score(a0.counts, a0.times_s) if algo in ("original", "revised") else None
        title = (
            f"Figure {fig_no}: " if fig_no else ""
        ) + f"Action {a0.name}, {algo} detector, {n} key poses, error {err:.2f} deg"
        p = plot_keyposes(
            a0.counts,
            a0.times_s,
            kps.indices,
            fig_dir / f"fig{fig_no}_{algo}.png",
            title=title,
            score=score,
            score_label="dissimilarity rho",
        )
        caption = (
            f"Each panel is one motor of the robot over the {a0.times_s[-1]:.0f} s of Action {a0.name}: the line is "
            f"every frame the camera gave, the marked points are the key poses this detector kept "
            f"({n} of {len(a0.counts)}); the robot redraws the motion by straight lines between "
            f"them, {err:.2f} degrees off on average (equation 4)."
        )
        if score is not None:
            caption += (
                " The top panel is the dissimilarity of each frame to its neighbours that this detector thresholds."
            )
        heading = f"Figure {fig_no}: " if fig_no else "keyclone: "
        figs.append(Figure(f"fig{fig_no}_{algo}", f"{heading}key poses by {what}", p, caption))
    progress.step("figures: clustering (Figure 12) and groups (Figure 3)")
    kp, kt, g = stored_action(lib, a0.event["action_id"])
    cen, tol = np.asarray(lib.codebook.centroids).reshape(-1, N_JOINTS), float(lib.codebook.tolerance_deg)
    t5 = clustering_errors(lib, a0.event["action_id"], a0)
    p = F.plot_clustering(
        a0.counts,
        a0.times_s,
        kp,
        kt,
        cen[g],
        fig_dir / "fig12_clustering.png",
        title=f"Figure 12: Action {a0.name}, key poses without clustering (error "
        f"{np.mean(t5['without_clustering']):.2f} deg) and with it ({np.mean(t5['with_clustering']):.2f} deg)",
    )
    figs.append(
        Figure(
            "fig12",
            "Figure 12: key poses without and with clustering",
            p,
            "Blue: the key poses as the library replays them. Red: the same key poses replaced by the "
            "centre of their group, which is all the paper stores (a series of group IDs); the gap "
            "between red and the grey demonstration is the precision that storage gives up "
            "(per-joint numbers in the Table 5 analogue above).",
        )
    )
    stored = [stored_action(lib, a.event["action_id"]) for a in actions if a.event.get("decision") == "stored"]
    all_kp, all_g = np.vstack([s[0] for s in stored]), np.concatenate([s[2] for s in stored])
    p = F.plot_groups(
        all_kp,
        all_g,
        cen,
        fig_dir / "fig3_groups.png",
        tolerance_deg=tol,
        title=f"Figure 3: {len(cen)} groups of key poses in the library",
    )
    figs.append(
        Figure(
            "fig3",
            "Figure 3: the groups",
            p,
            "Left: every stored key pose (six joint angles squeezed onto the two directions in "
            "which they vary most), coloured by group; red dots are the group centres, each standing "
            "for all the poses of its group. Right: the clustering tree that joins the most similar "
            "key poses first; the branches below the red line (the tolerance) become one group.",
        )
    )
    progress.step("figures: replay with and without the continuous bit (Figures 4 and 7)")
    nc, c = replays["no_continuous"], replays["continuous"]
    runs = {"without continuous bit": nc, "with continuous bit": c}
    title = f"Figures 4 and 7: replay of Action {a0.name} on the simulated robot"
    p = F.plot_replay(runs, fig_dir / "fig4_7_replay.png", reference=(a0.times_s, a0.counts), title=title)
    figs.append(
        Figure(
            "fig4_7",
            "Figures 4 and 7: replay without and with the continuous bit",
            p,
            f"Orange: the goal sent to each motor; blue: where the simulated motor actually was; grey: "
            f"the demonstration. Top row without the continuous bit: the motors halt at key poses "
            f"({nc['standstills']} standstills, red crosses). Bottom row with it: {c['standstills']} standstills.",
        )
    )
    return figs


def clustering_errors(lib, action_id, act: ActionData) -> dict:
    """Table 5 analogue: equation 4 per joint of a stored action's replay, without and with clustering."""
    from ..robot.replay import interpolate_counts

    kp, kt, g = stored_action(lib, action_id)
    cen = np.asarray(lib.codebook.centroids).reshape(-1, N_JOINTS)
    t = np.asarray(act.times_s, dtype=np.float64)

    def err(poses) -> list[float]:
        rec = interpolate_counts(kt, np.asarray(poses, dtype=np.float64), t - t[0])
        return [round(float(x), 3) for x in np.mean(np.abs(rec - act.counts), axis=0) * DEG_PER_COUNT]

    return {
        "joints": [j.paper_name for j in JOINTS],
        "tolerance_deg": float(lib.codebook.tolerance_deg),
        "without_clustering": err(kp),
        "with_clustering": err(cen[g]),
    }


def make_video(cfg: DemoConfig, rep_act: ActionData, replay: dict, degraded: list[str]):
    from ..report.video import side_by_side_video

    if not (frames := replay.get("frames")):
        degraded.append(f"no replay.mp4 (no MuJoCo render: {replay.get('render_error')})")
        return None
    return side_by_side_video(rep_act.skeleton, frames, cfg.out_dir / "replay.mp4", fps=cfg.video_fps)
