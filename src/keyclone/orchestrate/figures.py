"""Which figures and tables a demo run gets: ``report.figures`` / ``keypose_plots`` / ``video`` on what
``orchestrate.demo`` collected (the demonstrations, the library, the replays). Reads the library only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..kinematics.joints import JOINTS, N_JOINTS
from .base import ActionData, DemoConfig, Progress


def stored_action(lib, action_id) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(key-pose counts (K,6), times (K,), group ids (K,)) of a stored action: what a replay commands."""
    sa = lib.get(action_id)
    return np.asarray(sa.keyposes_counts), np.asarray(sa.keyposes_t_s), np.asarray(sa.group_ids)


def codebook_arrays(lib) -> tuple[np.ndarray, float]:
    cb = lib.codebook
    return np.asarray(cb.centroids).reshape(-1, N_JOINTS), float(cb.tolerance_deg)


def _verdict_text(a: ActionData, names_by_id: dict) -> str:
    ev = a.event or {}
    d = ev.get("decision")
    sim = ev.get("similarity")
    if d == "duplicate":
        return f"recognised as {names_by_id.get(ev.get('matched_id'), ev.get('matched_id'))} (similarity {sim:.2f})"
    if d == "stored":
        return f"stored (new), {ev.get('keyposes')} key poses"
    return f"{d}: {ev.get('reason', '')}"


DETECTORS_COMPARED = (  # (figure number, algorithm, what it is); 0 = not a paper figure
    (9, "condition", "the condition detector (speed / direction change, ref. [17])"),
    (10, "original", "the original dissimilarity detector (equation 1, ref. [18])"),
    (11, "revised", "the paper's revised dissimilarity detector (equation 2)"),
    (0, "keyclone", "keyclone's own streaming detector (what the PC side sends)"),
)


def keypose_comparison(act: ActionData, count: int) -> list[tuple]:
    """The detectors of Figures 9-11 (and keyclone's) on one action at an equal number of key poses.

    ``count`` = the number of key poses the library kept for the action (Table 3 compares
    detectors at equal counts); 0 = each detector's own default. Returns
    ``[(figure number, algorithm, description, KeyPoses)]``.
    """
    from ..keypose import detect

    out = []
    for fig_no, algo, what in DETECTORS_COMPARED:
        try:
            kps = (
                detect(act.counts, act.times_s, algorithm=algo, count=count)
                if count >= 2
                else detect(act.counts, act.times_s, algorithm=algo)
            )
        except (KeyError, ValueError, InputError):
            continue  # a detector this build lacks, or that cannot reach the count
        out.append((fig_no, algo, what, kps))
    return out


def make_figures(
    cfg: DemoConfig,
    actions: list[ActionData],
    lib,
    replays: dict,
    rep_act: ActionData,
    rep_id,
    comparison: list,
    degraded: list[str],
    progress: Progress,
) -> list:
    from ..report import figures as F
    from ..report.html import Figure
    from ..report.keypose_plots import plot_keyposes

    fig_dir = cfg.out_dir / "figures"
    figs = []
    a0 = rep_act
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
    # Figures 9-11: key poses of the replayed action by the detectors, at an equal count.
    progress.step("figures: key poses per joint (Figures 9-11)")
    for fig_no, algo, what, kps in comparison:
        path = fig_dir / f"fig{fig_no}_{algo}.png"
        title = (
            f"Figure {fig_no}: " if fig_no else ""
        ) + f"Action {a0.name}, {algo} detector, {len(kps.indices)} key poses, error {kps.error_deg:.2f} deg"
        score = None
        if algo in ("original", "revised"):  # Figures 10 and 11 (a): the dissimilarity value of each frame
            from ..keypose import get_detector

            score = get_detector(algo).score(a0.counts, a0.times_s)
        p = plot_keyposes(
            a0.counts, a0.times_s, kps.indices, path, title=title, score=score, score_label="dissimilarity rho"
        )
        figs.append(
            Figure(
                f"fig{fig_no}_{algo}",
                f"Figure {fig_no if fig_no else ''}: key poses by {what}".replace("Figure : ", "keyclone: "),
                Path(p),
                f"Each panel is one motor of the robot over the {a0.times_s[-1]:.0f} s of Action {a0.name}: the line is "
                f"every frame the camera gave, the marked points are the key poses this detector kept "
                f"({len(kps.indices)} of {len(a0.counts)}); the robot redraws the motion by straight lines between "
                f"them, {kps.error_deg:.2f} degrees off on average (equation 4)."
                + (
                    " The top panel is the dissimilarity of each frame to its neighbours that this detector thresholds."
                    if score is not None
                    else ""
                ),
            )
        )
    # Figure 12: with and without clustering.
    progress.step("figures: clustering (Figure 12) and groups (Figure 3)")
    kp, kt, g = stored_action(lib, rep_id)
    cen, _tol = codebook_arrays(lib)
    t5 = clustering_errors(lib, rep_id, a0)
    p = F.plot_clustering(
        a0.counts,
        a0.times_s,
        kp,
        kt,
        cen[g],
        fig_dir / "fig12_clustering.png",
        title=f"Figure 12: Action {a0.name}, key poses without clustering (error "
        f"{np.mean(t5['without_clustering']):.2f} deg) and with it "
        f"({np.mean(t5['with_clustering']):.2f} deg)",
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
    # Figure 3: the groups.
    all_kp, all_g = [], []
    for act in actions:
        if act.event.get("decision") == "stored":
            c, _, g = stored_action(lib, act.event["action_id"])
            all_kp.append(c)
            all_g.append(g)
    cen, tol = codebook_arrays(lib)
    if all_kp:
        p = F.plot_groups(
            np.vstack(all_kp),
            np.concatenate(all_g),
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
    # Figures 4 and 7: replay.
    progress.step("figures: replay with and without the continuous bit (Figures 4 and 7)")
    runs = {"without continuous bit": replays["no_continuous"], "with continuous bit": replays["continuous"]}
    p = F.plot_replay(
        runs,
        fig_dir / "fig4_7_replay.png",
        reference=(a0.times_s, a0.counts),
        title=f"Figures 4 and 7: replay of Action {a0.name} on the simulated robot",
    )
    nc, c = replays["no_continuous"], replays["continuous"]
    figs.append(
        Figure(
            "fig4_7",
            "Figures 4 and 7: replay without and with the continuous bit",
            p,
            f"Orange: the goal sent to each motor; blue: where the simulated motor actually was; grey: "
            f"the demonstration. Top row without the continuous bit: the motors halt at key poses "
            f"({nc['standstills']} standstills, red crosses). Bottom row with it: "
            f"{c['standstills']} standstills.",
        )
    )
    p = F.plot_replay_zoom(runs, fig_dir / "fig4_7_zoom.png")
    figs.append(
        Figure(
            "fig4_7_zoom",
            "Figures 4 and 7, close up: one joint's position and speed",
            p,
            "The joint that moves most, both replays overlaid. Where the speed drops to zero in the "
            "middle of the motion, the robot stood still (vertical lines).",
        )
    )
    return figs


def motion_error_deg(kp_counts, kp_t_s, counts, times_s) -> np.ndarray:
    """Equation 4 per joint (6,): mean |key poses interpolated linearly in time - original| in degrees."""
    from ..kinematics.joints import DEG_PER_COUNT

    t = np.asarray(times_s, dtype=np.float64)
    t = t - t[0]
    kp = np.asarray(kp_counts, dtype=np.float64).reshape(-1, N_JOINTS)
    kt = np.asarray(kp_t_s, dtype=np.float64).reshape(-1)
    rec = np.stack([np.interp(t, kt, kp[:, j]) for j in range(N_JOINTS)], axis=1)
    return np.mean(np.abs(rec - np.asarray(counts, dtype=np.float64)), axis=0) * DEG_PER_COUNT


def clustering_errors(lib, action_id, act: ActionData) -> dict:
    """Table 5 analogue: per-joint error of a stored action's replay, without and with clustering."""
    kp, kt, g = stored_action(lib, action_id)
    cen, tol = codebook_arrays(lib)
    return {
        "joints": [j.paper_name for j in JOINTS],
        "tolerance_deg": tol,
        "without_clustering": [round(float(x), 3) for x in motion_error_deg(kp, kt, act.counts, act.times_s)],
        "with_clustering": [round(float(x), 3) for x in motion_error_deg(cen[g], kt, act.counts, act.times_s)],
    }


def make_video(cfg: DemoConfig, rep_act: ActionData, replay: dict, degraded: list[str]) -> Path | None:
    from ..report.video import side_by_side_video

    frames = replay.get("frames")
    if not frames:
        degraded.append(f"robot view in the video (no MuJoCo render: {replay.get('render_error')}; stick figure)")
        return side_by_side_video(
            rep_act.skeleton, replay["t_s"], replay["measured_counts"], cfg.out_dir / "replay.mp4", fps=cfg.video_fps
        )
    return side_by_side_video(
        rep_act.skeleton,
        replay["t_s"],
        replay["measured_counts"],
        cfg.out_dir / "replay.mp4",
        fps=cfg.video_fps,
        robot_frames=frames,
    )
