"""``keyclone demo``: the paper's experiment end to end, callable from tests.

The robot side (``keyclone robot``, sim backend, a fresh library) and the PC side (``keyclone stream``)
run as two processes over authenticated UDP on 127.0.0.1; then Action I is replayed from the library on
sim with and without the continuous bit. The outcome is what the parts report, never adjusted.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import KeycloneError
from ..kinematics.joints import N_JOINTS
from .base import PAPER_NAMES, ActionData, DemoConfig, Progress

TABLE2_GROUP_ID_BYTES = 3000  # paper Table 2: "about 3 KB" an action stored as group IDs
TABLE2_MOTOR_COUNTS_BYTES = 100_000  # paper Table 2: "about 100 KB" an action stored as motor counts
RAW_BYTES_PER_FRAME = 2 * N_JOINTS  # six uint16 counts
ACTION_TIMEOUT_S = 60.0  # longest wait for the robot's decision on one action
EVENTS = ("robot-events.jsonl", "robot-commands.jsonl")
_OUTPUTS = ("library.sqlite", "library.sqlite-wal", "library.sqlite-shm", *EVENTS, "robot.log", "demo.key")
_OUTPUTS += ("summary.json", "report.html", "replay.mp4")


def _keyclone(*args: str, **kw) -> subprocess.Popen:
    """A ``keyclone`` subprocess with this checkout's sources, in its own session (stopped by ``_stop``)."""
    env = {"MUJOCO_GL": "egl", **os.environ, "PYTHONUNBUFFERED": "1"}
    src = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return subprocess.Popen([sys.executable, "-m", "keyclone.cli.main", *args], env=env, start_new_session=True, **kw)


def _stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> int:
    """SIGTERM one child we started, then SIGKILL if it does not end in time."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
    return proc.returncode


def load_actions(cfg: DemoConfig) -> list[ActionData]:
    """The demonstrations (skeleton -> counts) as the PC side computes them."""
    from ..kinematics import solve
    from ..source import load

    out = []
    for name, src in [(p.stem, str(p)) for p in cfg.inputs] or [(n, f"demo:{n}:{cfg.seed}") for n in cfg.names]:
        skel = load(src)
        traj = solve(skel)
        out.append(ActionData(name, src, skel, traj.counts, traj.times_s))
    return out


def _read_events(path: Path, kind: str) -> list[dict]:
    """The robot's JSON-lines events of one kind ("ready", "action", "stats", ...)."""
    events = []
    for line in path.read_text(encoding="utf-8").splitlines() if path.is_file() else []:
        try:
            ev = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(ev, dict) and ev.get("event") == kind:
            events.append(ev)
    return events


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        out.update(_flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def run_link(cfg: DemoConfig, actions: list[ActionData], progress: Progress) -> dict:
    """The robot process and one stream process for all actions; returns the link's facts and fills
    each ``action.event`` with the robot's decision on it."""
    from ..link.packet import write_key

    out = cfg.out_dir
    key, events_path, commands, robot_log = (out / n for n in ("demo.key", *EVENTS, "robot.log"))
    write_key(key)
    # port 0: the robot binds any free port and names it in its "ready" event (no race)
    robot_args = ["robot", "--listen", "127.0.0.1:0", "--key", str(key), "--backend", "sim"]
    robot_args += ["--db", str(out / "library.sqlite"), "--log-commands", str(commands), "--events", str(events_path)]
    progress.step("robot side: keyclone robot --backend sim (simulated humanoid, fresh library)")
    facts = {
        "mode": "two processes, authenticated UDP on 127.0.0.1",
        "robot_command": "keyclone " + " ".join(robot_args),
    }
    with open(robot_log, "w", encoding="utf-8") as log_f:
        robot = _keyclone(*robot_args, stdout=log_f, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 30.0
            while not (ready := _read_events(events_path, "ready")):
                if robot.poll() is not None:
                    tail = robot_log.read_text(encoding="utf-8")[-800:]
                    raise KeycloneError(f"keyclone robot exited ({robot.returncode}) at start: {tail}")
                if time.monotonic() > deadline:
                    raise KeycloneError(f"keyclone robot did not report it listens within 30 s; see {robot_log}")
                time.sleep(0.05)
            port = facts["port"] = int(str(ready[0].get("listen", "")).rpartition(":")[2] or 0)
            progress.done(f"robot side ready, listening on 127.0.0.1:{port}")
            stream_args = ["stream", *[a.source for a in actions], "--to", f"127.0.0.1:{port}", "--key", str(key)]
            stream_args += ["--pace", cfg.pace]
            facts["stream_command"] = "keyclone " + " ".join(stream_args)
            progress.step(f"PC side: keyclone stream ({len(actions)} actions, pace {cfg.pace}); robot emulates live")
            stream = _keyclone(*stream_args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                _await_decisions(actions, robot, stream, events_path, robot_log, progress)
                out_s, _ = stream.communicate(timeout=30)
            finally:
                _stop(stream)
            if streamed := [json.loads(x) for x in out_s.splitlines() if x.startswith("{")]:
                facts["stream"] = {k: v for k, v in streamed[-1].items() if isinstance(v, (int, float, str))}
        finally:
            facts["robot_exit"] = _stop(robot)
    facts["commands_logged"] = sum(1 for _ in open(commands, encoding="utf-8")) if commands.is_file() else 0
    if stats := _read_events(events_path, "stats"):
        flat = _flatten(stats[-1]).items()
        facts["robot_stats"] = {k: v for k, v in flat if type(v) in (int, float) and k != "t"}
    return facts


def _await_decisions(actions, robot, stream, events_path: Path, robot_log: Path, progress: Progress) -> None:
    """Wait for the robot's memorization decision on every action (its ``action`` events, in order)."""
    deadline = time.monotonic() + ACTION_TIMEOUT_S * len(actions)
    seen = 0
    while True:
        evs = _read_events(events_path, "action")
        for act, ev in zip(actions[seen:], evs[seen:]):
            act.event, sim = ev, ev.get("similarity")
            as_ = f" as action {ev.get('matched_id')}" if ev.get("decision") == "duplicate" else ""
            progress.done(
                f"action {act.name}: {ev.get('decision')}{as_}"
                + (f" (similarity {sim:.2f})" if isinstance(sim, float) else "")
            )
        seen = max(seen, min(len(evs), len(actions)))
        if seen >= len(actions):
            return
        name, why = actions[seen].name, None
        if robot.poll() is not None:
            why = f"keyclone robot exited ({robot.returncode}) before deciding on action {name}; see {robot_log}"
        elif stream.poll() not in (None, 0):
            why = f"keyclone stream failed (exit {stream.returncode}): {stream.stderr.read().strip()[-800:]}"
        elif time.monotonic() > deadline:
            why = f"no memorization decision for action {name} in time; see {robot_log} and {events_path}"
        if why:
            raise KeycloneError(why)
        time.sleep(0.05)


def _num(x):
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return round(float(x), 4) if np.isfinite(x) else None
    return x


def summarize_actions(actions: list[ActionData]) -> list[dict]:
    """The ``actions`` list of summary.json, from the robot's decisions (names from the order of actions)."""
    id_to_name, rows = {}, []
    for act in actions:
        ev = act.event or {}
        if ev.get("decision") == "stored" and ev.get("action_id") is not None:
            id_to_name[ev["action_id"]] = act.name
        mid, dup = ev.get("matched_id"), ev.get("decision") == "duplicate"
        rows.append(
            {
                "name": act.name,
                "source": act.source,
                "frames": int(len(act.counts)),
                "duration_s": _num(float(act.times_s[-1] - act.times_s[0])) if len(act.times_s) else 0.0,
                "decision": ev.get("decision"),
                "action_id": ev.get("action_id"),
                "matched": id_to_name.get(mid, None if mid is None else str(mid)) if dup else None,
                "matched_id": mid if dup else None,
                "best_match": id_to_name.get(mid) if not dup and mid is not None else None,
                **{k: _num(ev.get(k)) for k in ("similarity", "keyposes", "bytes")},
                "raw_bytes": int(len(act.counts)) * RAW_BYTES_PER_FRAME,
                "reason": ev.get("reason") or "",
            }
        )
    return rows


def paper_outcome(rows: list[dict]) -> tuple[bool | None, list[str]]:
    """Did the run give the paper's outcome (I, II, IV stored; III recognised as I)? With notes if not."""
    by = {r["name"]: r for r in rows}
    if not all(n in by for n in PAPER_NAMES):
        return None, []
    notes = []
    for n in ("I", "II", "IV", "III"):
        r = by[n]
        if not (r["decision"] == "stored" if n != "III" else r["decision"] == "duplicate" and r["matched"] == "I"):
            as_ = f" as {r['matched']}" if r.get("matched") else ""
            paper = "recognises it as Action I" if n == "III" else "stores it"
            notes.append(f"Action {n} was {r['decision']}{as_} (similarity {r['similarity']}); the paper {paper}.")
    return not notes, notes


def _standstill_starts(t_s, measured, ref_t_s, ref_counts, still_counts: int = 1) -> list[float]:
    """Start times of the standstill runs, by the definition of ``robot.replay.count_standstills``."""
    from ..robot.replay import interpolate_counts

    t, pos = np.asarray(t_s, dtype=np.float64), np.asarray(measured, dtype=np.float64)
    if len(t) < 2:
        return []
    ref = interpolate_counts(ref_t_s, ref_counts, t)
    still = np.all(np.abs(np.diff(pos, axis=0)) <= still_counts, axis=1)
    ref_moves = np.any(np.abs(np.diff(ref, axis=0)) > still_counts, axis=1)
    run = still & ref_moves & (t[1:] <= float(np.asarray(ref_t_s)[-1]) + 1e-9)
    return [float(t[k]) for k in np.flatnonzero(run & ~np.r_[False, run[:-1]]) + 1]


def replay_on_sim(kp_counts, kp_t_s, ref: ActionData, continuous: bool, *, video_fps: float | None = None) -> dict:
    """Replay key poses on a fresh simulated robot (``robot.replay`` through the safety layer): the replay
    report's fields plus ``t_s``, ``goal_counts`` (the goal in force at each step), ``measured_counts``,
    ``standstill_t_s``; with ``video_fps``, ``frames`` (None when no OpenGL context, with ``render_error``)."""
    import io
    from types import SimpleNamespace

    from ..robot.replay import ReplayConfig, plan_replay, run_replay
    from ..robot.safety import SafetyLayer
    from ..robot.sim import SimBackend

    kp = np.asarray(kp_counts)
    backend = SimBackend(initial_counts=kp[0])  # starts on the first key pose: replay clock = sim clock
    backend.connect()
    frames, render_error, goals = None, None, []
    if video_fps:
        from ..robot.render import FrameRecorder

        try:
            rec = FrameRecorder(
                backend.model, backend.data, 480, 360, camera="front", fps=video_fps, keep=True, light=True
            )
            backend.recorder = rec
        except Exception as e:  # no EGL / OSMesa: no video
            render_error = str(e)
    goal_log = SimpleNamespace(write=lambda counts, source, extra=None: goals.append((backend.time_s, list(counts))))
    log = io.StringIO()
    try:
        report = run_replay(
            backend,
            SafetyLayer(backend, log=goal_log),
            plan_replay(kp, kp_t_s, continuous=continuous),
            ReplayConfig(continuous=continuous),
            reference_counts=ref.counts,
            reference_t_s=ref.times_s,
            log_positions=log,
            go_to_start=False,
        )
        frames = backend.recorder.kept if backend.recorder is not None else None
    finally:
        backend.disconnect()
    rows = [json.loads(x) for x in log.getvalue().splitlines() if x.strip()]
    t = np.array([r["t"] for r in rows], dtype=np.float64)
    meas = np.array([r["counts"] for r in rows], dtype=np.int64).reshape(-1, N_JOINTS)
    gt = np.array([g[0] for g in goals])
    gc = np.array([g[1] for g in goals]).reshape(-1, N_JOINTS)
    # the goal in force at each logged instant (commands are sent right after the reading)
    gi = np.clip(np.searchsorted(gt, t + 1e-9, side="right") - 1, 0, max(len(gt) - 1, 0))
    return {
        **report.to_dict(),
        "t_s": t,
        "measured_counts": meas,
        "goal_counts": gc[gi] if len(gc) else None,
        "standstill_t_s": _standstill_starts(t, meas, ref.times_s - ref.times_s[0], ref.counts),
        "frames": frames,
        "render_error": render_error,
    }


def run_demo(cfg: DemoConfig, progress: Progress | None = None) -> dict:
    """Run the whole demo; returns the summary (also written to ``out_dir/summary.json``)."""
    from .. import __version__
    from ..library import Library
    from .figures import clustering_errors, keypose_comparison, make_figures, make_video, stored_action

    progress = progress or Progress()
    t0 = time.monotonic()
    cfg.out_dir.mkdir(parents=True, exist_ok=True)
    for name in _OUTPUTS:  # only what a previous demo wrote; never anything else in the folder
        (cfg.out_dir / name).unlink(missing_ok=True)
    shutil.rmtree(cfg.out_dir / "figures", ignore_errors=True)
    degraded: list[str] = []  # what ran in a reduced form here (e.g. no OpenGL: no video)
    progress.step("PC side: demonstrations -> joint angles -> motor counts")
    actions = load_actions(cfg)
    timings = {"prepare_s": time.monotonic() - t0}
    t1 = time.monotonic()
    link = run_link(cfg, actions, progress)
    timings["actions_s"] = time.monotonic() - t1
    lib = Library.open(str(cfg.out_dir / "library.sqlite"), create=False)
    rows = summarize_actions(actions)
    as_paper, notes = paper_outcome(rows) if not cfg.inputs else (None, [])
    stored = [r for r in rows if r["decision"] == "stored"]
    all_bytes = stored and all(r["bytes"] is not None for r in stored)
    st = lib.stats()
    m = lib.config.match
    summary: dict = {
        "keyclone_version": __version__,
        "created": time.strftime("%Y-%m-%d %H:%M:%S"),
        "config": {
            "pace": cfg.pace,
            "seed": cfg.seed,
            "inputs": [str(p) for p in cfg.inputs],
            "names": [a.name for a in actions],
        },
        "link": link,
        "actions": rows,
        "outcome_as_paper": as_paper,
        "outcome_notes": notes,
        "storage": {
            "table2_group_id_bytes": TABLE2_GROUP_ID_BYTES,
            "table2_motor_counts_bytes": TABLE2_MOTOR_COUNTS_BYTES,
            "bytes_per_action_mean": _num(float(np.mean([r["bytes"] for r in stored]))) if all_bytes else None,
            "raw_counts_bytes_per_action_mean": _num(float(np.mean([r["raw_bytes"] for r in stored])))
            if stored
            else None,
            **{k: _num(v) for k, v in st.items() if isinstance(v, (int, float, np.number))},
            "breakdown": st.get("breakdown", {}),
        },
        "match": {
            **{k: getattr(m, k) for k in ("threshold", "series", "normaliser", "match_tolerance_deg")},
            "note": "similarity is the best stored match at or above the threshold; 0.0 means no stored action reached it",
        },
    }
    # replay Action I (else the first stored action)
    stored_acts = [a for a in actions if a.event.get("decision") == "stored"]
    rep = next((a for a in stored_acts if a.name == "I"), stored_acts[0] if stored_acts else None)
    figs, video = [], None
    if rep is not None:
        rep_id = rep.event["action_id"]
        t2 = time.monotonic()
        progress.step(f"replay Action {rep.name} from the library on sim, with and without the continuous bit")
        kp, kt, _ = stored_action(lib, rep_id)
        replays = {
            "continuous": replay_on_sim(kp, kt, rep, True, video_fps=cfg.video_fps if cfg.video else None),
            "no_continuous": replay_on_sim(kp, kt, rep, False),
        }
        fields = ("standstills", "tracking_rms_deg", "duration_s", "commands")
        summary["replay"] = {
            "action": rep.name,
            "action_id": rep_id,
            "command": f"keyclone replay {rep_id} --db {cfg.out_dir / 'library.sqlite'} --backend sim "
            f"--input {rep.source} --json [--no-continuous]",
            **{k: {f: _num(v[f]) for f in fields if f in v} for k, v in replays.items()},
        }
        nc, c = replays["no_continuous"]["standstills"], replays["continuous"]["standstills"]
        progress.done(f"replay: standstills {nc} without / {c} with the continuous bit")
        timings["replay_s"] = time.monotonic() - t2
        summary["table5"] = clustering_errors(lib, rep_id, rep)
        comparison = keypose_comparison(rep, int(rep.event.get("keyposes") or 0))
        summary["table3"] = [
            {"algorithm": algo, "keyposes": int(len(k.indices)), "error_deg": _num(k.error_deg)}
            for _, algo, _, k in comparison
        ]
        if cfg.report:
            t3 = time.monotonic()
            figs = make_figures(cfg.out_dir / "figures", actions, lib, replays, rep, comparison, progress)
            timings["figures_s"] = time.monotonic() - t3
        if cfg.video:
            t4 = time.monotonic()
            progress.step("video: the robot replays Action I beside the demonstrator (replay.mp4)")
            video = make_video(cfg, rep, replays["continuous"], degraded)
            timings["video_s"] = time.monotonic() - t4
    lib.close()
    summary["degraded"] = degraded
    summary["elapsed_s"] = round(time.monotonic() - t0, 2)
    summary["timings_s"] = {k: round(v, 2) for k, v in timings.items()}
    (cfg.out_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=_num) + "\n", encoding="utf-8")
    if cfg.report:
        from ..report.html import write_report

        write_report(cfg.out_dir / "report.html", summary, figs, video)
    return summary
