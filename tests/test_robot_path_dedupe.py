"""What the robot memorizes: the bench's robot entry is the stream's counts and a robot's own decisions."""

import json
import subprocess
import sys

import numpy as np
import pytest

from keyclone.bench import dedupe as ev
from keyclone.kinematics import solve
from keyclone.library import MatchConfig
from keyclone.link.stream import stream_counts
from keyclone.source import demo_action


def _demo_item(name, seed=0):
    sk = demo_action(name, seed=seed)
    tr = solve(sk)
    return ev.Item(
        action=name,
        subject=1,
        execution=seed + 1,
        path=f"demo:{name}:{seed}",
        counts=tr.counts.astype(np.int64),
        times_s=np.asarray(sk.times_s, dtype=np.float64),
    )


def test_stream_items_are_the_counts_keyclone_stream_sends():
    items = [_demo_item(n) for n in ("I", "II", "III", "IV")]
    cache = {}
    got = ev.stream_items(items, cache)
    for it, s in zip(items, got):
        want = stream_counts(it.counts, it.times_s)
        assert np.array_equal(s.counts, want)
        assert not np.array_equal(s.counts, it.counts)  # the filter did change them
        assert s.path == it.path
        # the times as the packets carry them: whole ms since the first frame (Figure 2's frame time)
        assert np.array_equal(s.times_s, np.round((it.times_s - it.times_s[0]) * 1000) / 1000)
        assert np.allclose(s.times_s * 1000, np.round(s.times_s * 1000), atol=1e-9)
        assert np.max(np.abs(s.times_s - (it.times_s - it.times_s[0]))) <= 0.0005
    assert ev.stream_items(items, cache)[0].counts is got[0].counts  # cached by path


def test_the_robot_method_runs_on_the_streamed_counts_in_its_own_cache():
    items = [_demo_item(n, seed) for n in ("I", "II") for seed in (0, 1)]
    cache = {}
    ev.dedupe_figures(items, ev.KEYCLONE, cache, log=lambda *a: None, train=())
    r = ev.dedupe_figures(items, ev.ROBOT, cache, log=lambda *a: None, train=())
    assert r["at_shipped_threshold"]["threshold"] == MatchConfig().verify_threshold  # the library's own decision
    sub = cache[("counts", "stream")]
    kp_raw = ev.storage_keyposes(items[0], ev.KEYCLONE, cache)[0]
    kp_stream = sub[(items[0].path, "tracks")][0]
    assert not np.array_equal(kp_raw, kp_stream)  # same path, other counts: never mixed up


def test_method_counts_is_checked():
    with pytest.raises(ValueError, match="counts"):
        ev.dedupe_figures([_demo_item("I")], ev.Method("m", MatchConfig(), counts="filtered"), {}, log=lambda *a: None)


@pytest.mark.skipif(not ev.DEFAULT_DATA.is_dir(), reason=f"MSR Action3D not found at {ev.DEFAULT_DATA}")
def test_a_robot_over_udp_decides_as_the_bench_says(tmp_path):
    """`keyclone robot` + `keyclone stream` on real UDP: the robot's decisions are the bench's robot entry's."""
    order = ev.subject_order(ev.load_msr(log=lambda *a: None), 4)[:16]
    kc = [sys.executable, "-m", "keyclone"]
    key = tmp_path / "k.key"
    subprocess.run([*kc, "keygen", str(key)], check=True, capture_output=True)
    robot = subprocess.Popen(
        [
            *kc,
            "robot",
            "--listen",
            "127.0.0.1:0",
            "--key",
            str(key),
            "--backend",
            "mock",
            "--db",
            str(tmp_path / "lib.sqlite"),
            "--exit-after-idle",
            "4",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # events on stdout
    try:
        ready = json.loads(robot.stdout.readline() or "{}")  # the first event names the port it got
        assert ready.get("event") == "ready", robot.stderr.read()
        r = subprocess.run(
            [
                *kc,
                "stream",
                *[it.path for it in order],
                "--to",
                ready["listen"],
                "--key",
                str(key),
                "--pace",
                "fast",
                "--fast-rate-hz",
                "300",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
        rest, _ = robot.communicate(timeout=120)
    finally:
        robot.kill()
    events = [json.loads(line) for line in rest.splitlines()]
    acts = [e for e in events if e["event"] == "action"]
    assert [a["frames"] for a in acts] == [len(it.counts) for it in order]  # nothing lost on 127.0.0.1
    sim = ev.simulate(ev.stream_items(order, {}), ev.ROBOT, MatchConfig().verify_threshold, {})
    assert [a["decision"] == "duplicate" for a in acts] == [skipped for _, skipped, _ in sim]
    ids = {}  # the robot's action ids, in the order it stored them
    for a, (it, skipped, matched) in zip(acts, sim):
        if skipped:
            assert a["matched_id"] == ids[matched.path]
        else:
            ids[it.path] = a["action_id"]
    assert any(skipped for _, skipped, _ in sim) and not all(skipped for _, skipped, _ in sim)
