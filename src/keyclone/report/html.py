"""The demo's self-contained HTML report (``demo-out/report.html``): the summary (``summary.json``'s
dict), the figures (PNGs embedded as data URIs) and the video (embedded when small enough, else
linked beside the report). No scripts, fonts or styles from the network; it only formats."""

from __future__ import annotations

import base64
import html
import mimetypes
import re
from dataclasses import dataclass
from pathlib import Path

# Above this, the video is linked (relative path) instead of embedded.
MAX_EMBED_VIDEO_BYTES = 24 * 1024 * 1024

PAPER_TABLE7 = {"I": 69, "II": 121, "III": 83, "IV": 93}  # key poses of 250 frames, paper Table 7
PAPER_EXPECTED = {"I": "stored", "II": "stored", "III": "duplicate", "IV": "stored"}


@dataclass(frozen=True)
class Figure:
    key: str  # short id, used as the HTML element id
    title: str  # heading, names the paper's figure it reproduces
    path: Path  # PNG file
    caption: str  # one or two sentences a newcomer understands


def _esc(x) -> str:
    return html.escape("" if x is None else str(x))


def _data_uri(path: Path, mime: str | None = None) -> str:
    mime = mime or mimetypes.guess_type(str(path))[0] or "application/octet-stream"
    return f"data:{mime};base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def _fmt(x, digits: int = 2) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if x != x:  # NaN
            return "–"
        return f"{x:.{digits}f}"
    return str(x)


def _table(headers: list[str], rows: list[list], *, cls: str = "") -> str:
    h = "".join(f"<th>{_esc(c)}</th>" for c in headers)
    body = "".join("<tr>" + "".join(f"<td>{_esc(_fmt(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>'


def similarity_text(a: dict, threshold: float | None) -> str:
    """The similarity as a person should read it: a number for a match, "below T" when none reached T."""
    sim = a.get("similarity")
    if a.get("decision") == "stored" and not sim and threshold is not None:
        return f"below {threshold:.2f}"
    return _fmt(sim)


def _verdict(summary: dict) -> str:
    acts = summary.get("actions", [])
    parts = []
    for a in acts:
        if a.get("decision") == "duplicate":
            parts.append(
                f"recognised <b>{_esc(a['name'])}</b> as <b>{_esc(a.get('matched'))}</b> "
                f"(similarity {_fmt(a.get('similarity'))})"
            )
        else:
            parts.append(f"{_esc(a.get('decision'))} <b>{_esc(a['name'])}</b>")
    s = "The robot " + ", ".join(parts) + "." if parts else "No action was processed."
    if summary.get("outcome_as_paper") is True:
        s += " This is the outcome the paper reports (I, II and IV stored, III recognised as I)."
    elif summary.get("outcome_as_paper") is False:
        s += (
            " <span class='warn'>This is NOT the outcome the paper reports (I, II and IV stored, III "
            "recognised as I); see the notes below.</span>"
        )
    return s


def _tables(summary: dict) -> str:
    acts = summary.get("actions", [])
    out = []
    out.append("<h2>What the robot learned (Table 7 and the memorization decisions)</h2>")
    bad = " bad" if summary.get("outcome_as_paper") is False else ""
    out.append(f"<p class='verdict{bad}'>{_verdict(summary)}</p>")
    for note in summary.get("outcome_notes", []):
        out.append(f"<p class='warn'>{_esc(note)}</p>")
    thr = (summary.get("match") or {}).get("threshold")
    rows = []
    for a in acts:
        paper = PAPER_TABLE7.get(a.get("name"))
        rows.append(
            [
                a.get("name"),
                a.get("source", ""),
                f"{a.get('frames', '?')} → {a.get('keyposes', '?')}",
                f"250 → {paper}" if paper else "–",
                a.get("decision"),
                a.get("matched") or "–",
                similarity_text(a, thr),
                PAPER_EXPECTED.get(a.get("name"), "–"),
            ]
        )
    out.append(
        _table(
            [
                "action",
                "source",
                "frames → key poses",
                "paper (Table 7)",
                "decision",
                "matched",
                "similarity",
                "paper's decision",
            ],
            rows,
        )
    )
    out.append(
        "<p class='explain'>Each action is a few hundred frames of six motor counts; keyclone keeps only its "
        "<i>key poses</i> (the frames needed to redraw the motion by straight lines in time). The "
        "robot compares every new action with those it has stored (longest common subsequence of "
        "group IDs, equation 3): at or above the threshold"
        + (f" ({_fmt(thr)})" if thr is not None else "")
        + " it is a <i>duplicate</i> and is not stored "
        "again. The library reports the similarity of the match it found; for an action it stored, no stored "
        "action reached the threshold.</p>"
    )

    st = summary.get("storage", {})
    rows = []
    for a in acts:
        rows.append(
            [
                a.get("name"),
                a.get("bytes"),
                a.get("raw_bytes"),
                _fmt(a["bytes"] / a["raw_bytes"] * 100, 1) + " %" if a.get("bytes") and a.get("raw_bytes") else "–",
            ]
        )
    out.append("<h2>Storage per action (Table 2)</h2>")
    out.append(_table(["action", "bytes stored", "raw counts (12 bytes a frame)", "stored / raw"], rows))
    out.append(
        _table(
            ["", "compact form", "motor counts"],
            [
                ["paper, Table 2 (an action)", "about 3 KB (group IDs)", "about 100 KB"],
                [
                    "this run (mean over stored actions)",
                    _fmt(st.get("bytes_per_action_mean"), 0)
                    + " B (per-joint key-pose tracks: the record a replay decodes)",
                    _fmt(st.get("raw_counts_bytes_per_action_mean"), 0) + " B (uint16, every frame)",
                ],
            ],
        )
    )
    extra = []
    for k in ("groups", "db_bytes", "bytes_per_frame"):
        if k in st:
            extra.append(f"{k.replace('_', ' ')}: {_fmt(st[k])}")
    if extra:
        out.append(
            "<p class='explain'>Library: " + _esc("; ".join(extra)) + ". The stored bytes are what the "
            "library says an action costs (its encoding); the raw figure is six uint16 counts for every "
            "frame, the paper's 'motor counts' format without any overhead.</p>"
        )

    rp = summary.get("replay", {})
    if rp:
        out.append(f"<h2>Replay of Action {_esc(rp.get('action', 'I'))} from the library (Figures 4 and 7)</h2>")
        rows = []
        for key, label in (("no_continuous", "without continuous bit"), ("continuous", "with continuous bit")):
            r = rp.get(key) or {}
            rows.append(
                [label, r.get("standstills"), r.get("tracking_rms_deg"), r.get("duration_s"), r.get("commands")]
            )
        out.append(_table(["replay", "standstills", "tracking RMS (deg)", "duration (s)", "motor commands"], rows))
        out.append(
            "<p class='explain'>A <i>standstill</i> is an instant in the middle of the action where every "
            "motor stopped although the demonstration kept moving: the jerky replay of the paper's Figure 4. "
            "The <i>continuous bit</i> pushes each goal a little beyond the key pose while the motion goes "
            "on, so the motors do not halt at every key pose (Figure 7). keyclone's replay with the bit "
            "(<code>--advance track</code>, the default) also sends goals on the recorded clock, several a "
            "key-pose interval, hence its many more motor commands; the paper's key-pose-by-key-pose version "
            "is <code>--advance joint</code> (docs/benchmarks/replay.md compares them). Tracking RMS compares "
            "the simulated robot's measured joint angles with the demonstration.</p>"
        )
        if rp.get("command"):
            out.append(
                f"<p class='explain'>The same replay by hand (it starts from the robot's rest pose, so "
                f"the figures differ a little): <code>{_esc(rp['command'])}</code></p>"
            )
    t3 = summary.get("table3") or []
    if t3:
        out.append(
            f"<h2>Key-pose detectors at an equal number of key poses (Table 3, Action {_esc(rp.get('action', 'I'))})</h2>"
        )
        paper = {"condition": 1.24146, "original": 2.74349, "revised": 0.91062}
        out.append(
            _table(
                ["detector", "key poses", "error (deg, equation 4)", "paper (Table 3, 250 → 100)"],
                [[r["algorithm"], r["keyposes"], r["error_deg"], paper.get(r["algorithm"])] for r in t3],
            )
        )
        out.append(
            "<p class='explain'>The error is how far, on average over the six joints and every frame, the "
            "motion redrawn from the key poses (straight lines in time) is from the demonstration.</p>"
        )
    t5 = summary.get("table5")
    if t5:
        out.append(f"<h2>Error added by clustering, per joint (Table 5, Action {_esc(rp.get('action', 'I'))})</h2>")
        out.append(
            _table(
                ["error (deg)", *t5["joints"]],
                [
                    ["key poses as stored (without clustering)", *t5["without_clustering"]],
                    ["key poses replaced by their group centre (with clustering)", *t5["with_clustering"]],
                    ["paper, without clustering", 2.088, 2.625, 2.159, 2.499, 4.053, 2.711],
                    ["paper, with clustering", 2.263, 2.656, 2.386, 2.695, 4.390, 3.306],
                ],
            )
        )
        out.append(
            f"<p class='explain'>Equation 4 per joint: the replayed motion (key poses joined by straight "
            "lines in time) against the demonstration as the PC computed it, before its jitter filter (so "
            "the filter's smoothing and lag count as error too). Groups are "
            f"{_fmt(t5.get('tolerance_deg'), 0)} degrees wide (largest joint difference to the group centre). "
            "keyclone replays the stored key poses; the group IDs are what it compares actions by.</p>"
        )
    link = summary.get("link", {})
    if link:
        out.append("<h2>The link</h2>")
        st = link.get("stream", {})
        rs = link.get("robot_stats", {})
        rows = [
            ["how", link.get("mode")],
            ["PC side", link.get("stream_command")],
            ["robot side", link.get("robot_command")],
        ]
        for label, v in (
            ("packets sent", st.get("packets")),
            ("datagrams received", rs.get("link.datagrams")),
            ("accepted (authentic, in order)", rs.get("link.accepted")),
            ("motor commands logged", link.get("commands_logged")),
            ("values clamped to Table 6", rs.get("safety.clamped_values")),
            ("robot work per packet, median ms", rs.get("work_ms.median")),
        ):
            if v is not None:
                rows.append([label, v])
        out.append(_table(["", ""], rows))
    fb = summary.get("degraded") or []
    if fb:
        out.append("<p class='warn'>Ran in a reduced form on this machine: " + _esc(", ".join(fb)) + ".</p>")
    return "\n".join(out)


_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,'DejaVu Sans',sans-serif;max-width:1180px;
margin:1.5em auto;padding:0 1em;color:#1d2330;line-height:1.45}
h1{font-size:1.7em;margin-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #dde;padding-bottom:.2em}
table{border-collapse:collapse;margin:.6em 0 1em 0;font-size:.92em}
th,td{border:1px solid #ccd;padding:.25em .6em;text-align:left}th{background:#f0f2f7}
figure{margin:1em 0 2em 0}figure img{max-width:100%;border:1px solid #e4e6ee}
figcaption{font-size:.93em;color:#333;margin-top:.3em}
.explain{font-size:.93em;color:#333}.warn{color:#a02020;font-weight:600}
.verdict{font-size:1.08em;background:#f3f8f1;border-left:4px solid #5a5;padding:.5em .8em}
.verdict.bad{background:#fbf3ea;border-left-color:#d08a2a}
video{max-width:100%;border:1px solid #ccd;background:#000}
dl dt{font-weight:600;margin-top:.4em}.meta{color:#667;font-size:.9em}
.toc{font-size:.9em;margin:.8em 0;line-height:1.8}.toc a{color:#2a5db0;text-decoration:none}
"""

_GLOSSARY = [
    (
        "key pose",
        "a frame the motion cannot be redrawn without: between key poses the robot moves in a "
        "straight line (in joint space) over the recorded time.",
    ),
    (
        "group",
        "key poses closer than a tolerance share a group (a cluster with a centroid). The paper stores "
        "an action as its series of group IDs plus the time between key poses; keyclone stores per-joint "
        "key-pose tracks and uses the group-ID series to search for duplicates.",
    ),
    ("action", "one demonstration, from the moment the person starts moving until they stop."),
    (
        "similarity",
        "how much of two actions' group-ID series they have in common (longest common "
        "subsequence, divided by the longer length, equation 3).",
    ),
    (
        "continuous bit",
        "a flag sent with each key pose that says the arm is still moving; the robot then "
        "aims slightly past the key pose so it does not halt there.",
    ),
    ("motor counts", "what a Dynamixel MX-28 understands: 4096 counts a turn, 2048 the centre, 0.088 degrees a count."),
]


def render_report(
    summary: dict,
    figures: list[Figure],
    video: Path | None = None,
    *,
    out_dir: Path | None = None,
    title: str = "keyclone demo report",
) -> str:
    """The report as one HTML string (figures embedded; video embedded or relative to ``out_dir``)."""
    parts = [
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{_esc(title)}</title>"
        f"<meta name='viewport' content='width=device-width, initial-scale=1'><style>{_CSS}</style></head><body>"
    ]
    parts.append(f"<h1>{_esc(title)}</h1>")
    cfg = summary.get("config", {})
    parts.append(
        "<p class='meta'>"
        + _esc(
            f"keyclone {summary.get('keyclone_version', '?')} · {summary.get('created', '')} · "
            f"input: {', '.join(cfg.get('inputs') or []) or 'built-in demonstrator (seed ' + str(cfg.get('seed', 0)) + ')'} · "
            f"pace: {cfg.get('pace', '?')} · demo took {_fmt(summary.get('elapsed_s'), 1)} s"
        )
        + "</p>"
    )
    rep_name = (summary.get("replay") or {}).get("action", "I")
    if cfg.get("inputs"):
        who = (
            f"A person recorded with a depth camera ({len(cfg['inputs'])} recordings, one action each) "
            "performs the actions"
        )
        paper = ""
    else:
        who = "A person (here: keyclone's built-in demonstrator, a synthetic skeleton) performs four actions"
        paper = " The paper's experiment: Action II is unlike I, III repeats I, IV shares I's later part."
    parts.append(
        f"<p>{_esc(who)}. The PC turns each skeleton frame into six upper-body motor counts and sends "
        "them over authenticated UDP to the robot (here: a simulated ROBOTIS-OP2-like humanoid), which "
        "copies the motion live, keeps only the key poses, and stores each action it does not know yet. "
        f"Then it replays Action {_esc(rep_name)} from its memory.{paper}</p>"
    )
    parts.append(_tables(summary))
    if video is not None and Path(video).is_file():
        v = Path(video)
        parts.append(f"<h2>Video: the robot replays Action {_esc(rep_name)} beside the demonstration (Figure 14)</h2>")
        if v.stat().st_size <= MAX_EMBED_VIDEO_BYTES:
            src = _data_uri(v, "video/mp4")
        else:  # linked beside the report
            src = str(v.relative_to(out_dir)) if out_dir is not None and v.is_relative_to(out_dir) else v.name
        parts.append(f"<figure><video id='video' controls muted loop playsinline preload='auto' src='{src}'></video>")
        parts.append(
            f"<figcaption>Left: the demonstrator's skeleton as the camera saw it. Right: the simulated "
            f"robot (MuJoCo) replaying Action {_esc(rep_name)} from the library with the continuous bit. The file is "
            f"also beside this report as <a href='{_esc(v.name)}'>{_esc(v.name)}</a>.</figcaption></figure>"
        )
    parts.append("<h2>Figures</h2>")
    for f in figures:
        parts.append(
            f"<figure id='{_esc(f.key)}'><h3>{_esc(f.title)}</h3>"
            f"<img class='fig' src='{_data_uri(Path(f.path), 'image/png')}' alt='{_esc(f.title)}'>"
            f"<figcaption>{_esc(f.caption)}</figcaption></figure>"
        )
    parts.append("<h2>Words used here</h2><dl>")
    for term, text in _GLOSSARY:
        parts.append(f"<dt>{_esc(term)}</dt><dd>{_esc(text)}</dd>")
    parts.append(
        "</dl><p class='meta'>Reproduce: <code>keyclone demo --out DIR</code> (or <code>make demo</code>). "
        "The same numbers are in <code>summary.json</code> beside this file.</p></body></html>"
    )
    return _with_contents("\n".join(parts))


def _with_contents(page: str) -> str:
    """Give every <h2> an id and put a list of links to them after the first paragraph."""
    links = []

    def anchor(m):
        k = len(links)
        links.append(f"<a href='#s{k}'>{m.group(1)}</a>")
        return f"<h2 id='s{k}'>{m.group(1)}</h2>"

    page = re.sub(r"<h2>(.*?)</h2>", anchor, page)
    nav = "<nav class='toc'>Contents: " + " · ".join(links) + "</nav>"
    i = page.find("</p>", page.find("<h1>"))
    i = page.find("</p>", i + 4)  # after the meta line and the introduction
    return page[: i + 4] + nav + page[i + 4 :] if i >= 0 else page


def write_report(
    out_html: str | Path,
    summary: dict,
    figures: list[Figure],
    video: Path | None = None,
    *,
    title: str = "keyclone demo report",
) -> Path:
    out = Path(out_html)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_report(summary, figures, video, out_dir=out.parent, title=title), encoding="utf-8")
    return out
