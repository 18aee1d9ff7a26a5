"""The demo report opens from disk in headless Chromium: every image and the video load.

Chromium is Debian's ``chromium`` (``make chromium`` / ``scripts/ensure-chromium.sh``
installs it when missing); without it these tests skip with a reason.
The helpers ``find_chromium`` / ``check_in_chromium`` / ``screenshot`` are also used by
``tests/test_demo.py`` on the report of a real demo run.
"""

from __future__ import annotations

import html as html_mod
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from keyclone.kinematics.joints import CENTER_COUNT, N_JOINTS

_CHECK_JS = r"""
<script>
(function () {
  function result() {
    var imgs = Array.prototype.map.call(document.images, function (im) {
      return {id: im.id || (im.closest('figure') || {}).id || '', complete: im.complete, w: im.naturalWidth,
              h: im.naturalHeight};
    });
    var vids = Array.prototype.map.call(document.querySelectorAll('video'), function (v) {
      return {id: v.id, readyState: v.readyState, w: v.videoWidth, h: v.videoHeight,
              duration: isFinite(v.duration) ? v.duration : -1, error: v.error ? v.error.code : 0};
    });
    return {images: imgs, videos: vids, title: document.title};
  }
  function settled() {
    var ok = Array.prototype.every.call(document.images, function (im) { return im.complete; });
    return ok && Array.prototype.every.call(document.querySelectorAll('video'), function (v) {
      return v.readyState >= 2 || v.error;
    });
  }
  var tries = 0;
  function poll() {
    tries += 1;
    if (settled() || tries > 100) {
      var pre = document.createElement('pre');
      pre.id = 'kc-check';
      pre.textContent = 'KC' + 'CHECK' + JSON.stringify(result()) + 'KC' + 'END';
      document.body.appendChild(pre);
    } else {
      setTimeout(poll, 100);
    }
  }
  window.addEventListener('load', function () { setTimeout(poll, 50); });
})();
</script>
"""

_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-extensions",
    "--mute-audio",
    "--hide-scrollbars",
]


def find_chromium() -> str:
    """Path of a Chromium executable, or skip the test with the reason."""
    for exe in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(exe)
        if p:
            return p
    pytest.skip(
        "headless Chromium not installed: run `make chromium` (scripts/ensure-chromium.sh, "
        "needs root and apt) to enable the report browser test"
    )


def _chromium(args: list[str], user_dir: Path, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    exe = find_chromium()
    try:
        return subprocess.run(
            [exe, *_FLAGS, f"--user-data-dir={user_dir}", *args], capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        pytest.skip(f"{exe} did not finish within {timeout_s:.0f} s (cannot run a headless browser here)")


def check_in_chromium(report: Path, tmp: Path) -> dict:
    """Load ``report`` (a copy beside it, with a checking script) and return what the page saw."""
    html = report.read_text(encoding="utf-8")
    assert "</body>" in html
    probe = report.with_name("_browser_check_" + report.name)
    probe.write_text(html.replace("</body>", _CHECK_JS + "</body>"), encoding="utf-8")
    try:
        p = _chromium(["--virtual-time-budget=15000", "--dump-dom", probe.resolve().as_uri()], tmp / "ud-dom")
    finally:
        probe.unlink(missing_ok=True)
    m = re.search(r"KCCHECK(.*?)KCEND", p.stdout, re.S)
    if m is None:
        if not p.stdout.strip():
            pytest.skip(f"chromium could not load a page here (exit {p.returncode}): {p.stderr.strip()[-300:]}")
        raise AssertionError(f"the checking script did not run; chromium said: {p.stderr.strip()[-500:]}")
    return json.loads(html_mod.unescape(m.group(1)))


def screenshot(report: Path, out_png: Path, tmp: Path, height_px: int = 5200) -> Path:
    p = _chromium(
        [
            f"--window-size=1280,{height_px}",
            "--virtual-time-budget=8000",
            f"--screenshot={out_png}",
            report.resolve().as_uri(),
        ],
        tmp / "ud-shot",
    )
    if not out_png.is_file():
        pytest.skip(f"chromium made no screenshot (exit {p.returncode}): {p.stderr.strip()[-300:]}")
    return out_png


def assert_all_loaded(res: dict, *, min_images: int, video: bool) -> None:
    imgs = res["images"]
    assert len(imgs) >= min_images, f"expected at least {min_images} images, the page has {len(imgs)}"
    broken = [i for i in imgs if not (i["complete"] and i["w"] > 0 and i["h"] > 0)]
    assert not broken, f"images that did not load: {broken}"
    if video:
        assert len(res["videos"]) == 1, res["videos"]
        v = res["videos"][0]
        assert v["error"] == 0, f"video error code {v['error']} (MEDIA_ERR_*)"
        assert v["readyState"] >= 2, f"video not decodable (readyState {v['readyState']})"
        assert v["w"] > 0 and v["h"] > 0 and v["duration"] > 0


def assert_not_blank(png: Path) -> None:
    import matplotlib.image as mpimg

    a = mpimg.imread(str(png))
    assert a.ndim == 3 and a.shape[0] > 500 and a.shape[1] >= 1000
    # a rendered report has text and figures: many distinct grey levels, not a blank page
    grey = (a[..., :3].mean(axis=2) * 255).astype(np.uint8)
    assert len(np.unique(grey)) > 50
    assert (grey < 128).mean() > 0.005


# ----------------------------------------------------------------- a small report, no other part needed


@pytest.fixture(scope="module")
def small_report(tmp_path_factory) -> Path:
    from keyclone.report import figures as F
    from keyclone.report.html import Figure, write_report
    from keyclone.report.keypose_plots import plot_keyposes
    from keyclone.report.video import write_mp4
    from keyclone.source.skeleton import Skeleton

    out = tmp_path_factory.mktemp("report")
    t = np.linspace(0, 3, 50)
    counts = (CENTER_COUNT + 300 * np.sin(np.outer(t, np.arange(1, N_JOINTS + 1)) * 0.8)).astype(np.int64)
    counts[:, 2] = np.abs(counts[:, 2] - CENTER_COUNT) + CENTER_COUNT  # keep l_shoulder_pitch >= 2048
    idx = np.array([0, 10, 20, 30, 40, 49])
    f1 = F.plot_actions_overview([("I", t, counts, "stored"), ("II", t, counts[::-1], "stored")], out / "ov.png")
    f2 = F.plot_clustering(counts, t, counts[idx], t[idx], counts[idx] + 10, out / "cl.png")
    f3 = F.plot_groups(counts[idx], np.arange(len(idx)) % 3, counts[idx[:3]], out / "gr.png", tolerance_deg=12)
    runs = {
        "off": {"t_s": t, "goal_counts": counts, "measured_counts": counts - 5, "standstill_t_s": [1.0]},
        "on": {"t_s": t, "goal_counts": None, "measured_counts": counts + 5, "standstill_t_s": []},
    }
    f4 = F.plot_replay(runs, out / "rp.png", reference=(t, counts))
    f5 = F.plot_stored_action(t[idx], counts[idx], out / "sa.png", reference=(t, counts))
    f6 = plot_keyposes(counts, t, idx, out / "kp.png", title="test")
    figs = [Figure(f"f{i}", f"figure {i}", p, "caption") for i, p in enumerate((f1, f2, f3, f4, f5, f6))]
    frames = (np.full((96, 160, 3), 40 * k % 255, dtype=np.uint8) for k in range(20))
    video = write_mp4(frames, out / "replay.mp4", fps=10)
    summary = {
        "actions": [
            {
                "name": "I",
                "decision": "stored",
                "matched": None,
                "similarity": 0.0,
                "keyposes": 6,
                "bytes": 40,
                "raw_bytes": 600,
                "frames": 50,
            }
        ],
        "replay": {
            "action": "I",
            "continuous": {"standstills": 0, "tracking_rms_deg": 1.0},
            "no_continuous": {"standstills": 3, "tracking_rms_deg": 2.0},
        },
    }
    _ = Skeleton  # the type the video module draws (covered by tests/test_report.py)
    return write_report(out / "report.html", summary, figs, video)


def test_report_is_self_contained(small_report: Path):
    html = small_report.read_text(encoding="utf-8")
    # nothing fetched from the network: no http(s) URL in any src/href/url()
    assert not re.search(r"""(src|href)\s*=\s*['"]\s*(https?:)?//""", html, re.I)
    assert "url(http" not in html.lower()
    srcs = re.findall(r"<img[^>]*\ssrc='([^']*)'", html)
    assert len(srcs) == 6 and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert re.search(r"<video[^>]*src='data:video/mp4;base64,", html)


def test_report_loads_in_chromium(small_report: Path, tmp_path: Path):
    res = check_in_chromium(small_report, tmp_path)
    assert_all_loaded(res, min_images=6, video=True)
    png = screenshot(small_report, tmp_path / "shot.png", tmp_path, height_px=2400)
    assert_not_blank(png)


def test_broken_image_is_detected(small_report: Path, tmp_path: Path):
    """The check can fail: a report whose image data is corrupt is reported as not loaded."""
    html = small_report.read_text(encoding="utf-8")
    bad = tmp_path / "bad.html"
    bad.write_text(
        re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]{40}", "data:image/png;base64,AAAA", html, count=1),
        encoding="utf-8",
    )
    res = check_in_chromium(bad, tmp_path)
    with pytest.raises(AssertionError, match="did not load"):
        assert_all_loaded(res, min_images=5, video=True)
