"""PC side: ActionPipeline fields, stream_actions over a real socket, and the Pacer."""

from __future__ import annotations

import json
import os
import threading
import time

import numpy as np
import pytest

from keyclone.errors import InputError
from keyclone.link.pacing import Pacer, RatePacer
from keyclone.link.packet import NO_GROUP
from keyclone.link.receiver import PacketReceiver
from keyclone.link.sender import PacketSender, parse_hostport
from keyclone.link.stream import ActionPipeline, FallbackDetector, StreamConfig, make_detector, stream_actions

KEY = os.urandom(32)
BASE = np.array([2000, 1500, 2500, 1800, 2000, 1000])


class Listening:
    """A receiver answering handshakes and collecting packets on its own thread, as the robot does."""

    def __init__(self, key: bytes) -> None:
        self.rx = PacketReceiver(key, ("127.0.0.1", 0))
        self.address = self.rx.address
        self.got: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            if self.rx.wait(0.02):
                self.got += [p for p, _ in self.rx.poll()]

    def take(self) -> list:
        """The packets so far, once none has arrived for 0.3 s."""
        n = -1
        while n != self.rx.stats.datagrams:
            n = self.rx.stats.datagrams
            time.sleep(0.3)
        got, self.got = self.got, []
        return got

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.rx.close()


class ScriptedDetector:
    """Decides fixed key poses with a fixed delay (to test the pipeline, not a detector)."""

    def __init__(self, keys, delay):
        self.keys, self.delay_frames, self.n = set(keys), delay, 0

    def push(self, counts, t_s):
        self.n += 1
        i = self.n - 1 - self.delay_frames
        return [i] if i in self.keys else []

    def finish(self):
        return [i for i in self.keys if i > self.n - 1 - self.delay_frames]


def motion(n=40):
    t = np.arange(n) / 15.0
    return np.rint(BASE + 200 * np.sin(t)[:, None]).astype(np.int64), t


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_pipeline_emits_every_frame_once_in_order_with_final_kp_bits(delay):
    counts, t = motion(40)
    keys = {5, 12, 20, 38}
    pipe = ActionPipeline(ScriptedDetector(keys, delay), StreamConfig(filter="none"), group_of=lambda c: 7)
    out = []
    for i in range(40):
        ready = pipe.push(counts[i], t[i])
        assert all(f.index <= i - delay for f in ready)  # nothing leaves before it is decided
        out += ready
    out += pipe.finish()
    assert [f.index for f in out] == list(range(40))
    assert [f.index for f in out if f.kp] == [0, 5, 12, 20, 38, 39]
    assert out[0].start and out[-1].end and not any(f.end for f in out[:-1])
    assert all((f.group_id == 7) == f.kp for f in out)
    assert all(f.interval_ms == 0 for f in out if not f.kp)
    kp_t = [f.t_s for f in out if f.kp]
    assert [f.interval_ms for f in out if f.kp] == [0] + [round((b - a) * 1000) for a, b in zip(kp_t, kp_t[1:])]
    assert [f.counts for f in out] == [tuple(c) for c in counts.tolist()]  # filter "none"
    assert pipe.late_keyposes == 0


def test_pipeline_cb_bit_and_filter_keeps_limits():
    n = 30
    counts = np.tile(BASE, (n, 1)).astype(float)
    counts[10:20, 0] += np.arange(10) * 30  # joint 0 moves during frames 10..19
    counts[5, 1] = np.nan  # a lost value holds the last one
    pipe = ActionPipeline(FallbackDetector(), StreamConfig(filter="one-euro"), group_of=None)
    out = []
    for i in range(n):
        out += pipe.push(counts[i], i / 15)
    out += pipe.finish()
    cb = [f.cb for f in out]
    assert not any(cb[:10]) and any(cb[11:20])
    assert all(f.group_id == NO_GROUP for f in out)
    assert all(1300 <= f.counts[0] <= 3072 for f in out)


def test_late_detector_decisions_are_counted_not_sent():
    class Liar(ScriptedDetector):
        def push(self, counts, t_s):
            self.n += 1
            return [0, self.n - 3] if self.n > 3 else []

    pipe = ActionPipeline(Liar(set(), 0), StreamConfig(filter="none"))
    for i in range(6):
        pipe.push(BASE, i / 15)
    assert pipe.late_keyposes > 0


def test_stream_actions_over_udp_numbers_actions_and_repeats_end():
    rx = Listening(KEY)
    cfg = StreamConfig(pace="fast", fast_rate_hz=2000, end_repeats=3)
    counts, t = motion(25)
    with PacketSender(KEY, rx.address) as tx:
        res = stream_actions(
            [(counts, t), (counts[:10], t[:10])], tx, lambda: ActionPipeline(FallbackDetector(), cfg), cfg
        )
    got = rx.take()
    rx.close()
    assert res.actions == 2 and res.packets == 25 + 10 + 6 == len(got)
    assert [p.seq for p in got] == list(range(1, len(got) + 1))
    a1 = [p for p in got if p.action == 1]
    assert len(a1) == 28 and a1[0].start and sum(p.start for p in got) == 2
    assert [p.end for p in a1] == [False] * 24 + [True] * 4
    assert len({p.frame_time_ms for p in a1[-4:]}) == 1
    assert all(p.session_id == res.session_id for p in got)


def test_make_detector_fallback_and_errors():
    assert isinstance(make_detector("fallback"), FallbackDetector)
    with pytest.raises((KeyError, ValueError)):
        make_detector("no-such-detector")


def test_parse_hostport():
    assert parse_hostport("127.0.0.1:9870") == ("127.0.0.1", 9870)
    for bad in ("nohost", ":9", "h:x", "h:70000"):
        with pytest.raises(InputError):
            parse_hostport(bad)


class FakeClock:
    def __init__(self):
        self.t = 100.0
        self.sleeps = []

    def __call__(self):
        return self.t

    def sleep(self, dt):
        self.sleeps.append(dt)
        self.t += dt + 0.003  # every sleep oversleeps by 3 ms


def test_pacer_absolute_deadlines_do_not_drift():
    clk = FakeClock()
    p = RatePacer(10.0, clock=clk, sleep=clk.sleep)
    for _ in range(100):
        p.tick()
    # relative sleeps of 0.1 s would end at 100 + 100 * 0.103; absolute deadlines end within one oversleep
    assert clk.t - 100.0 == pytest.approx(9.9, abs=0.004)


def test_pacer_reanchors_after_a_stall():
    clk = FakeClock()
    p = Pacer(clock=clk, sleep=clk.sleep, reanchor_after_s=0.05)
    p.wait_until(0.0)
    clk.t += 1.0  # a one-second stall
    assert p.wait_until(0.1) == pytest.approx(0.9)
    t = clk.t
    p.wait_until(0.2)  # the schedule moved: this waits ~0.1 s instead of firing at once
    assert clk.t - t == pytest.approx(0.1, abs=0.004)


def test_cli_stream_live_source_and_demo_reach_a_receiver(tmp_path, capsys):
    from keyclone.cli.main import main
    from keyclone.link.packet import read_key, write_key

    kp = write_key(tmp_path / "k.key")
    rx = Listening(read_key(kp))
    host, port = rx.address
    try:
        for src in (["--source", "demo:I"], ["--demo", "I"]):
            assert (
                main(
                    [
                        "stream",
                        *src,
                        "--to",
                        f"{host}:{port}",
                        "--key",
                        str(kp),
                        "--pace",
                        "fast",
                        "--fast-rate-hz",
                        "3000",
                    ]
                )
                == 0
            )
            res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
            got = rx.take()
            assert res["actions"] == 1 and len(got) == res["packets"] == res["frames"] + 4
            assert got[0].start and got[-1].end and sum(p.kp for p in got) >= 2
    finally:
        rx.close()


def test_cli_stream_with_db_sends_group_ids(tmp_path, capsys):
    from keyclone.cli.main import main
    from keyclone.kinematics import solve
    from keyclone.library import Library
    from keyclone.link.packet import read_key, write_key
    from keyclone.source import load

    tr = solve(load("demo:I"))
    db = tmp_path / "lib.db"
    lib = Library.open(db)
    assert lib.memorize(tr.counts, tr.times_s, name="I").decision == "stored"
    lib.close()
    kp = write_key(tmp_path / "k.key")
    rx = Listening(read_key(kp))
    host, port = rx.address
    try:
        assert (
            main(
                [
                    "stream",
                    "--demo",
                    "I",
                    "--db",
                    str(db),
                    "--to",
                    f"{host}:{port}",
                    "--key",
                    str(kp),
                    "--pace",
                    "fast",
                    "--fast-rate-hz",
                    "3000",
                ]
            )
            == 0
        )
        got = rx.take()
    finally:
        rx.close()
    kps = [p for p in got if p.kp]
    assert kps and all(p.group_id == NO_GROUP for p in got if not p.kp)
    assert sum(p.group_id != NO_GROUP for p in kps) > 0.5 * len(kps)  # the same action: its poses are known
    capsys.readouterr()
    assert (
        main(["stream", "--demo", "I", "--db", str(tmp_path / "none.db"), "--to", "127.0.0.1:9", "--key", str(kp)]) == 2
    )


def test_cli_stream_warns_when_the_sensor_only_inferred_an_arm(tmp_path, capsys):
    import dataclasses

    from keyclone.cli.main import main
    from keyclone.link.packet import read_key, write_key
    from keyclone.source import load, write_csv

    sk = load("demo:II", frames=(0, 59))
    conf = np.ones_like(sk.confidence)
    clean, guessed = tmp_path / "clean.csv", tmp_path / "guessed.csv"
    write_csv(dataclasses.replace(sk, confidence=conf), clean)
    conf[:40, sk.joint_names.index("elbow_left")] = 0.0  # two thirds of the frames: the left elbow was guessed
    write_csv(dataclasses.replace(sk, confidence=conf), guessed)
    kp = write_key(tmp_path / "k.key")
    rx = Listening(read_key(kp))
    host, port = rx.address
    try:
        assert (
            main(
                [
                    "stream",
                    str(clean),
                    str(guessed),
                    "--to",
                    f"{host}:{port}",
                    "--key",
                    str(kp),
                    "--pace",
                    "fast",
                    "--fast-rate-hz",
                    "3000",
                ]
            )
            == 0
        )
    finally:
        rx.close()
    out, err = capsys.readouterr()
    assert json.loads(out.strip().splitlines()[-1])["actions"] == 2  # warned, still streamed
    lines = [x for x in err.splitlines() if "warning: the sensor only inferred" in x]
    assert len(lines) == 1 and lines[0].startswith(f"{guessed}: ") and "in 67% of the frames" in lines[0]


def test_inferred_monitor_warns_once_per_episode():
    from keyclone.source.skeleton import InferredMonitor

    names = ("shoulder_left", "elbow_left", "wrist_left", "elbow_right", "wrist_right")
    m = InferredMonitor(names, window_s=1.0)
    seen, guessed = np.ones(5), np.array([1.0, 0.0, 1.0, 1.0, 1.0])  # the left elbow guessed
    t = np.arange(0, 6, 0.1)
    out = [m.update(x, guessed if 1.0 <= x < 2.5 or 4.0 <= x < 5.0 else seen) for x in t]
    when = [round(x, 1) for x, o in zip(t, out) if o is not None]
    assert len(when) == 2 and 1.2 <= when[0] <= 1.5 and 4.2 <= when[1] <= 4.5  # once per episode, after 30 % of 1 s
    assert "elbow or wrist" in next(o for o in out if o)
    quiet = InferredMonitor(("shoulder_left",), window_s=1.0)  # no arm joint known: never warns
    assert all(quiet.update(x, np.zeros(1)) is None for x in t)
    with pytest.raises(ValueError):
        InferredMonitor(names, window_s=0)


def test_cli_stream_live_source_warns_on_a_guessed_arm(tmp_path, capsys):
    import dataclasses

    from keyclone.cli.main import main
    from keyclone.link.packet import read_key, write_key
    from keyclone.source import load, write_csv

    sk = load("demo:II", frames=(0, 89))
    conf = np.ones_like(sk.confidence)
    conf[20:80, sk.joint_names.index("wrist_right")] = 0.0
    guessed = tmp_path / "guessed.csv"
    write_csv(dataclasses.replace(sk, confidence=conf), guessed)
    kp = write_key(tmp_path / "k.key")
    rx = Listening(read_key(kp))
    assert (
        main(
            [
                "stream",
                "--source",
                f"file:{guessed}",
                "--to",
                f"{rx.address[0]}:{rx.address[1]}",
                "--key",
                str(kp),
                "--pace",
                "fast",
                "--fast-rate-hz",
                "3000",
            ]
        )
        == 0
    )
    rx.close()
    err = capsys.readouterr().err
    assert err.count("warning (last 2 s): the sensor only inferred an elbow or wrist") == 1
