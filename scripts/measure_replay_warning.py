"""How well `keyclone replay --input`'s mismatch warning tells an action's own recording from others (MSR).

For every recording: its key poses as the library stores them (default storage; and the paper's
group IDs through a codebook clustered on s01-s03), the RMS distance to its own recording and to
every other recording of the same people that passes the duration check. Prints the figures
docs/benchmarks/replay.md quotes. Usage: .venv/bin/python scripts/measure_replay_warning.py [MSR_DIR]
"""

import sys

import numpy as np

from keyclone.bench import dedupe as ev
from keyclone.cli.replay import KEYPOSE_WARN_DEG, duration_mismatch, keypose_distance_deg
from keyclone.library.dedupe import label_action


def own_and_other(items, cache, method=ev.KEYCLONE, codebook0=None):
    """(own distances, other distances) in deg over ``items`` (others: same subject group, past the duration check)."""
    own, other = [], []
    for it in items:
        kp, kt = ev.storage_keyposes(it, method, cache)
        if codebook0 is not None:  # the paper's form: key poses replaced by their groups' centroids
            cb = codebook0.copy()
            gids, _ = label_action(kp, kt, None, cb, "groups", method.match)
            kp = cb.centroids[gids]
        own.append(keypose_distance_deg(it.counts, it.times_s, kp, kt))
        for o in items:
            if o is not it and not duration_mismatch(float(o.times_s[-1]), float(kt[-1] - kt[0])):
                other.append(keypose_distance_deg(o.counts, o.times_s, kp, kt))
    return np.array(own), np.array(other)


def main(data=None):
    items = ev.load_msr(data, log=lambda *a: None)
    cache = {}
    cb0 = ev.train_codebook(items, ev.PAPER, cache)
    for form, method, cb in (("default storage", ev.KEYCLONE, None), ("paper's group IDs", ev.PAPER, cb0)):
        for grp, subs in (("s01-s03", (1, 2, 3)), ("s04-s05", (4, 5))):
            own, other = own_and_other([it for it in items if it.subject in subs], cache, method, cb)
            print(
                f"{form}, {grp}: own recording median {np.median(own):.1f} max {own.max():.1f} deg, "
                f"{(own > KEYPOSE_WARN_DEG).sum()} of {len(own)} warned; other recordings median "
                f"{np.median(other):.1f} deg, {100 * (other > KEYPOSE_WARN_DEG).mean():.1f} % of {len(other)} warned"
            )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
