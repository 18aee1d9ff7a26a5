"""``keyclone bench link``: the link's figures on real UDP sockets on 127.0.0.1 (docs/benchmarks/link.md).

fuzz (random and mutated datagrams at a running robot), auth (unauthenticated, forged, replayed,
replayed into a restarted robot),
loss (30 % loss with reordering), latency (send -> logged motor command, a ``keyclone robot``
subprocess) and filter (the One Euro filter's jitter and lag on MSR Action3D).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import time
from pathlib import Path

from ..errors import InputError

BASE = (2000, 1500, 2500, 1800, 2000, 1000)  # the pose genuine packets vary around
FILTER_GRID = (
    (1.0, 0.0),
    (1.0, 0.0003),
    (1.5, 0.0003),
    (1.5, 0.001),
    (2.5, 0.0),
    (2.5, 0.0003),
    (2.5, 0.001),
    (3.5, 0.0),
)
DESCRIPTION = """\
The link's figures on real UDP sockets on 127.0.0.1 (docs/benchmarks/link.md): one JSON object on
stdout, progress on stderr, exit 1 when a check fails (field "ok"). fuzz: --datagrams random and
mutated datagrams at a running robot (mock backend); auth: unauthenticated, forged and replayed
packets, and the whole capture replayed into a restarted robot; loss: --loss-frames frames
through 30 % loss with reordering; latency: --latency-packets packets to a `keyclone robot`
subprocess; filter: the One Euro filter's jitter and lag on MSR Action3D (skipped without the
data or with --no-filter)."""


def register(bench_sub) -> None:
    p = bench_sub.add_parser(
        "link",
        help="fuzz, authentication, loss and latency figures of the link",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=DESCRIPTION,
        epilog="a quick look: keyclone bench link --datagrams 20000 --no-filter",
    )
    p.add_argument("--datagrams", type=int, default=1_000_000, help="random and mutated datagrams (default 1000000)")
    p.add_argument("--latency-packets", type=int, default=3000, help="packets timed end to end (default 3000, >= 10)")
    p.add_argument("--loss-frames", type=int, default=600, help="frames through the lossy link (default 600, >= 10)")
    p.add_argument("--out", metavar="FILE", help="write the results as JSON")
    p.add_argument("--seed", type=int, default=4, help="seed of the fuzz and the loss pattern (default 4)")
    p.add_argument(
        "--msr",
        "--msr-dir",
        "--data",
        dest="msr",
        metavar="DIR",
        help="MSR Action3D folder for the filter figures (default $KEYCLONE_MSR_DIR or ../shared/data/msr-action3d)",
    )
    p.add_argument("--no-filter", action="store_true", help="skip the filter figures")
    p.add_argument("--filter-grid", action="store_true", help="also try the One Euro parameter grid on s01-s03")
    p.set_defaults(func=cmd_bench_link)


def cmd_bench_link(args) -> int:
    if args.datagrams < 1 or args.latency_packets < 10 or args.loss_frames < 10:
        raise InputError("--datagrams must be >= 1, --latency-packets and --loss-frames >= 10")
    res = run_all(
        datagrams=args.datagrams,
        latency_packets=args.latency_packets,
        loss_frames=args.loss_frames,
        seed=args.seed,
        msr_dir=args.msr,
        with_filter=not args.no_filter,
        filter_grid=args.filter_grid,
        progress=lambda m: print(m, file=sys.stderr),
    )
    text = json.dumps(res, indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n", encoding="utf-8")
    print(text)
    return 0 if res.get("ok") else 1


def _wait(cond, timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.002)
    return cond()


def _server(key: bytes, **kw):
    from ..robot.mock import MockBackend
    from ..robot.server import RobotConfig, RobotServer

    mock = MockBackend(BASE, max_records=None)
    cfg = RobotConfig(listen=("127.0.0.1", 0), key=key, events_path=os.devnull, **kw)
    srv = RobotServer(cfg, backend=mock, warn=lambda msg: None)  # forged packets are the point here
    return srv, srv.serve_in_thread(), mock


def _stop(srv, th, *senders) -> dict:
    for tx in senders:
        tx.close()
    srv.stop()
    th.join(30)
    return srv.summary


def mutate(rng: random.Random, good: list[bytes]) -> bytes:
    """A datagram made from a genuine one: random bytes, cut, extended, replayed, re-tagged or bit-flipped."""
    from ..link.packet import PACKET_BYTES

    g = bytearray(rng.choice(good))
    kind = rng.randrange(8)
    if kind == 0:
        return os.urandom(rng.randrange(0, 200))
    if kind == 1:
        return bytes(g[: rng.randrange(0, PACKET_BYTES)])  # truncated
    if kind == 2:
        return bytes(g) + os.urandom(rng.randrange(1, 16))  # extended
    if kind == 3:
        return bytes(g)  # replayed
    if kind == 4:
        g[8:12] = rng.randrange(2**32).to_bytes(4, "big")  # new seq, old tag
        return bytes(g)
    if kind == 5:
        g[28:40] = os.urandom(12)  # other counts, old tag
        return bytes(g)
    if kind == 6:
        return bytes(g[:3]) + os.urandom(61)  # plausible header, random rest
    for _ in range(rng.randrange(1, 6)):
        b = rng.randrange(PACKET_BYTES * 8)
        g[b // 8] ^= 1 << (b % 8)
    return bytes(g)


def send_fuzz_batch(tx, rng: random.Random, good: list[bytes], count: int, p_genuine: float, genuine: int) -> int:
    """Send ``count`` datagrams: a genuine packet near BASE with probability ``p_genuine`` (always
    while none was sent yet; kept in ``good``), else a :func:`mutate` of an earlier genuine one.
    ``genuine`` is how many genuine ones were sent before; returns the new count."""
    for _ in range(count):
        if rng.random() < p_genuine or not good:
            shift = rng.randrange(-300, 300)
            _, d = tx.send([min(4095, max(0, c + shift)) for c in BASE], action=1, frame_time_ms=genuine * 66)
            good.append(d)
            genuine += 1
        else:
            tx.send_raw(mutate(rng, good))
    return genuine


def bench_fuzz(n: int, seed: int = 4, log_path: str | None = None) -> dict:
    import numpy as np

    from ..kinematics.joints import within_limits
    from ..link.sender import PacketSender

    key = os.urandom(32)
    srv, th, mock = _server(key, log_commands=log_path)
    rng = random.Random(seed)
    tx = PacketSender(key, srv.address)
    good: list[bytes] = []
    genuine = sent = 0
    t0 = time.perf_counter()
    while sent < n:
        batch = min(500, n - sent)
        genuine = send_fuzz_batch(tx, rng, good, batch, 0.01, genuine)
        sent += batch
        if not _wait(lambda: srv.receiver.stats.datagrams >= sent - 100, 30) or not th.is_alive():
            break
    _wait(lambda: srv.receiver.stats.datagrams - srv.receiver.stats.handshakes >= sent, 30)
    alive = th.is_alive()
    dt = time.perf_counter() - t0
    link = _stop(srv, th, tx)["link"]
    out_of_limits = sum(0 if within_limits(c.counts) else 1 for c in mock.commands) + mock.violations
    if log_path:
        for line in open(log_path, encoding="utf-8"):
            out_of_limits += not within_limits(np.array(json.loads(line)["counts"]))
    return {
        "datagrams": sent,
        "genuine": genuine,
        "received": link["datagrams"],
        "accepted": link["accepted"],
        "rejected": link["rejected"],
        "robot_alive_throughout": alive,
        "out_of_limit_commands": out_of_limits,
        "seconds": round(dt, 1),
        "ok": alive
        and link["accepted"] == genuine
        and out_of_limits == 0
        and link["datagrams"] == sent + link["handshakes"],
    }


def bench_auth(n: int = 1000) -> dict:
    from ..link.packet import Packet, PacketCodec
    from ..link.sender import PacketSender

    key = os.urandom(32)
    srv, th, mock = _server(key)
    tx = PacketSender(key, srv.address).open()
    other = PacketCodec(os.urandom(32))
    genuine: list[bytes] = [tx.hello()]
    for i in range(n):
        genuine.append(tx.send([c + i % 50 for c in BASE], action=1, frame_time_ms=i * 66)[1])
        time.sleep(0.0002)
    _wait(lambda: srv.receiver.stats.datagrams >= n + 1, 10)
    for i in range(n):
        tx.send_raw(other.encode(tx.build(BASE, action=1, frame_time_ms=0)))  # unauthenticated: another key
        body = bytearray(genuine[i + 1][:48])
        body[28:30] = (4000).to_bytes(2, "big")  # forged: counts changed under the old tag
        tx.send_raw(bytes(body) + genuine[i + 1][48:])
        forged = Packet(tx.session_id, tx.seq + 10 + i, 0, 1, 0, (4000, 600, 4000, 1100, 3500, 100))
        tx.send_raw(tx.codec.encode(forged)[:48] + bytes(16))  # forged: zero tag
        tx.send_raw(genuine[i + 1])  # replayed
        if i % 100 == 99:
            _wait(lambda: srv.receiver.stats.datagrams >= n + 4 * (i + 1) - 50, 10)
    _wait(lambda: srv.receiver.stats.datagrams >= 5 * n + 1, 10)
    link = _stop(srv, th, tx)["link"]
    srv, th, _ = _server(key)  # the robot restarted: the whole capture, HELLO first, replayed into it
    replay = PacketSender(key, srv.address)
    for d in genuine:
        replay.send_raw(d)
    _wait(lambda: srv.receiver.stats.datagrams >= len(genuine), 10)
    after = _stop(srv, th, replay)["link"]
    rej = link["rejected"]
    return {
        "sent": {"unauthenticated": n, "forged": 2 * n, "replayed": n, "replayed_after_restart": n},
        "accepted": link["accepted"],
        "genuine": n,
        "rejected": rej,
        "after_restart": {"accepted": after["accepted"], "rejected": after["rejected"]},
        "ok": link["accepted"] == n and sum(rej.values()) == 4 * n and after["rejected"].get("tag") == n,
    }


class LossySender:
    """A ``PacketSender`` that drops ``loss`` of the datagrams and delays ``reorder`` of the rest by 1-3 places."""

    def __init__(self, key: bytes, to, *, loss=0.3, reorder=0.3, seed=0):
        from ..link.sender import PacketSender

        self.tx = PacketSender(key, to).open()  # the handshake goes through; the frames get the losses
        self.session_id = self.tx.session_id
        self.rng = random.Random(seed)
        self.loss, self.reorder = loss, reorder
        self.held: list[list] = []
        self.last_counts = None
        self.dropped = self.reordered = 0

    def send(self, counts, **fields):
        p = self.tx.build(counts, **fields)
        self.last_counts = p.counts
        data = self.tx.codec.encode(p)
        self._send_raw(data)
        return p, data

    def _send_raw(self, data: bytes) -> None:
        for h in self.held:
            h[1] -= 1
        for h in [h for h in self.held if h[1] <= 0]:
            self.held.remove(h)
            self.tx.send_raw(h[0])
        if self.rng.random() < self.loss:
            self.dropped += 1
        elif self.rng.random() < self.reorder:
            self.reordered += 1
            self.held.append([data, self.rng.randrange(1, 4)])
        else:
            self.tx.send_raw(data)

    def flush(self) -> None:
        for h in self.held:
            self.tx.send_raw(h[0])
        self.held = []

    def close(self) -> None:
        self.tx.close()


def bench_loss(frames: int = 600, seeds=(0, 1, 2, 3, 4)) -> dict:
    import numpy as np

    from ..link.stream import ActionPipeline, FallbackDetector, StreamConfig, stream_actions
    from ..robot.emulation import EmulationConfig

    runs = []
    for seed in seeds:
        key = os.urandom(32)
        srv, th, mock = _server(key, emulation=EmulationConfig(watchdog_ms=300))
        tx = LossySender(key, srv.address, seed=seed)
        t = np.arange(frames) / 15.0
        ph = np.random.default_rng(seed).uniform(0, 6.28, 6)
        counts = np.rint(np.array(BASE) + 300 * np.sin(2 * np.pi * 0.4 * t[:, None] + ph)).astype(np.int64)
        cfg = StreamConfig(pace="fast", fast_rate_hz=500)
        res = stream_actions([(counts, t)], tx, lambda: ActionPipeline(FallbackDetector(), cfg), cfg)
        tx.flush()
        goal = np.array(tx.last_counts)
        _wait(lambda: np.abs(mock.read_positions() - goal).max() <= 1, 20)
        time.sleep(0.2)
        err = int(np.abs(mock.read_positions() - goal).max())
        emu = _stop(srv, th, tx)["emulation"]
        runs.append(
            {
                "seed": seed,
                "packets": res.packets,
                "dropped": tx.dropped,
                "reordered": tx.reordered,
                "applied": emu["applied"],
                "late": emu["late"],
                "final_error_counts": err,
                "out_of_limit": mock.violations,
            }
        )
    return {"runs": runs, "ok": all(r["final_error_counts"] <= 1 and r["out_of_limit"] == 0 for r in runs)}


def bench_latency(
    n: int = 3000, rate_hz: float = 500.0, realtime_priority: int = 0, memorize: bool = False, action_frames: int = 250
) -> dict:
    """``realtime_priority`` > 0: robot subprocess and this sender both run SCHED_FIFO (if allowed).
    ``memorize``: the robot has a library and the packets form actions of ``action_frames`` frames,
    so each action is memorized while the next one streams."""
    import subprocess

    import numpy as np

    from ..link.pacing import RatePacer
    from ..link.packet import write_key
    from ..link.sender import PacketSender
    from ..robot.server import set_realtime_priority

    with tempfile.TemporaryDirectory() as d:
        kp = write_key(Path(d) / "k.key")
        key = bytes.fromhex(kp.read_text().strip())
        log = Path(d) / "cmd.jsonl"
        robot = f"robot --listen 127.0.0.1:0 --key {kp} --backend mock --log-commands {log} --log-time monotonic"
        robot += f" --exit-after-idle 2 --realtime-priority {realtime_priority}"
        robot += f" --db {Path(d) / 'lib.db'}" if memorize else ""
        proc = subprocess.Popen(
            [sys.executable, "-m", "keyclone.cli.main", *robot.split()],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        try:
            ready = json.loads(proc.stdout.readline())
            host, port = ready["listen"].rsplit(":", 1)
            sender_sched, old_policy = "normal", None
            if realtime_priority > 0:
                old_policy = (os.sched_getscheduler(0), os.sched_getparam(0))
                sender_sched = set_realtime_priority(realtime_priority)
            tx = PacketSender(key, (host, int(port))).open()
            pacer = RatePacer(rate_hz)
            t_send = {}
            amp = np.random.default_rng(0).uniform(100, 400, (n // action_frames + 1, 6))
            for i in range(n):
                pacer.tick()
                a, k = divmod(i, action_frames) if memorize else (0, i)
                c = np.clip(np.array(BASE) + np.rint(amp[a] * np.sin(k / (8.0 + a))), 0, 4095).astype(int)
                end = memorize and k == action_frames - 1
                p = tx.build(c, action=a + 1, frame_time_ms=int(k * 1000 / 15), start=k == 0, end=end)
                data = tx.codec.encode(p)
                t_send[p.seq] = time.monotonic()
                tx.send_raw(data)
            tx.close()
            if old_policy is not None:
                try:
                    os.sched_setscheduler(0, *old_policy)
                except OSError:
                    pass
            out, _ = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        events = [json.loads(x) for x in out.splitlines() if x.strip()]
        stats = events[-1]
        memo = [e.get("memorize_ms") for e in events if e.get("event") == "action" and e.get("memorize_ms")]
        lat = []
        for line in log.read_text().splitlines():
            x = json.loads(line)
            if x["source"] == "emulate" and x.get("seq") in t_send:
                lat.append(x["t"] - t_send[x["seq"]])
    lat_ms = np.array(lat) * 1e3
    res = {
        "packets": n,
        "rate_hz": rate_hz,
        "logged": int(lat_ms.size),
        "latency_ms": {
            "median": round(float(np.median(lat_ms)), 3),
            "p99": round(float(np.percentile(lat_ms, 99)), 3),
            "max": round(float(lat_ms.max()), 3),
        },
        "robot_work_ms": stats["work_ms"],
        "memorized": len(memo),
        "memorize_ms_median": float(np.median(memo)) if memo else None,
        "scheduling": {"robot": ready.get("scheduling"), "sender": sender_sched},
    }
    res["ok"] = res["latency_ms"]["p99"] <= 2.0 and (stats["work_ms"]["median"] or 0) <= 0.2
    return res


def bench_filter(msr_dir: Path, grid: bool = False) -> dict:
    """Jitter (RMS second difference) with and without the One Euro filter, and its lag (ms)."""
    import numpy as np

    from ..kinematics import solve
    from ..kinematics.filters import OneEuroConfig, filter_counts, jitter_rms, lag_ms
    from ..source import load

    sets = {}
    for label, subjects in (("tuning s01-s03", ("s01", "s02", "s03")), ("held-out s04-s05", ("s04", "s05"))):
        sets[label] = []
        for f in sorted(msr_dir.glob("*_skeleton3D.txt")):
            if f.name.split("_")[1] in subjects:
                try:
                    tr = solve(load(f))
                except InputError:
                    continue
                if tr.n_frames >= 20:
                    sets[label].append((tr.counts.astype(np.float64), tr.times_s))

    def measure(trs, cfg):
        j0, j1, lags = [], [], []
        for c, t in trs:
            fc = filter_counts(c, t, config=cfg)
            j0.append(jitter_rms(c))
            j1.append(jitter_rms(np.rint(fc)))
            lags.append(lag_ms(c, fc, t, max_ms=300, step_ms=5))
        return np.array(j0), np.array(j1), lags

    out: dict = {"config": OneEuroConfig().__dict__}
    if grid:
        out["grid s01-s03"] = []
        for mc, beta in FILTER_GRID:
            j0, j1, lags = measure(sets["tuning s01-s03"], OneEuroConfig(min_cutoff_hz=mc, beta=beta))
            ratio = round(float(np.median(j1 / np.maximum(j0, 1e-9))), 3)
            out["grid s01-s03"].append(
                {"min_cutoff_hz": mc, "beta": beta, "ratio_median": ratio, "lag_ms_median": float(np.median(lags))}
            )
    for label, trs in sets.items():
        j0, j1, lags = measure(trs, OneEuroConfig())
        out[label] = {
            "files": len(trs),
            "jitter_raw_median": round(float(np.median(j0)), 2),
            "jitter_filtered_median": round(float(np.median(j1)), 2),
            "ratio_median": round(float(np.median(j1 / np.maximum(j0, 1e-9))), 3),
            "lag_ms_median": float(np.median(lags)),
            "lag_ms_p90": float(np.percentile(lags, 90)),
        }
    return out


def run_all(
    datagrams: int = 1_000_000,
    latency_packets: int = 3000,
    loss_frames: int = 600,
    seed: int = 4,
    msr_dir: str | None = None,
    with_filter: bool = True,
    filter_grid: bool = False,
    progress=lambda m: None,
) -> dict:
    res: dict = {"machine": {"cpus": os.cpu_count(), "loadavg_start": [round(x, 2) for x in os.getloadavg()]}}
    progress("auth ...")
    res["auth"] = bench_auth(min(1000, max(10, datagrams // 100)))
    progress("loss ...")
    res["loss"] = bench_loss(loss_frames)
    for name, kw in (
        ("latency", {}),
        ("latency_fifo", {"realtime_priority": 10}),
        ("latency_memorizing", {"memorize": True}),
        ("latency_memorizing_fifo", {"memorize": True, "realtime_priority": 10}),
    ):
        progress(f"{name} ...")
        res[name] = bench_latency(latency_packets, **kw)
    progress(f"fuzz ({datagrams} datagrams) ...")
    with tempfile.TemporaryDirectory() as d:
        res["fuzz"] = bench_fuzz(datagrams, seed, log_path=str(Path(d) / "cmd.jsonl"))
    d = Path(msr_dir or os.environ.get("KEYCLONE_MSR_DIR") or Path.cwd().parent / "shared" / "data" / "msr-action3d")
    if not with_filter:
        res["filter"] = {"skipped": "--no-filter"}
    elif d.is_dir():
        progress("filter on MSR ...")
        res["filter"] = bench_filter(d, grid=filter_grid)
    else:
        res["filter"] = {"skipped": f"MSR Action3D not found at {d}"}
    res["machine"]["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    res["ok"] = all(res[k].get("ok", True) for k in ("auth", "loss", "fuzz")) and (
        res["latency"]["ok"] or res["latency_fifo"]["ok"]
    )
    return res
