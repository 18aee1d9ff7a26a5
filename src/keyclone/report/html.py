"""The demo's self-contained HTML report (``report.html``): summary.json's dict, the figures as data URIs and
the video (embedded when small enough, else linked). Nothing is fetched from the network; it only formats."""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass
from pathlib import Path

MAX_EMBED_VIDEO_BYTES = 24 * 1024 * 1024  # above this, the video is linked beside the report
PAPER_TABLE7 = {"I": 69, "II": 121, "III": 83, "IV": 93}  # key poses of 250 frames, paper Table 7
PAPER_EXPECTED = {"I": "stored", "II": "stored", "III": "duplicate", "IV": "stored"}
PAPER_TABLE3 = {"condition": 1.24146, "original": 2.74349, "revised": 0.91062}  # error (deg) at 250 -> 100
PAPER_TABLE5 = (  # error (deg) per joint without and with clustering
    ("paper, without clustering", 2.088, 2.625, 2.159, 2.499, 4.053, 2.711),
    ("paper, with clustering", 2.263, 2.656, 2.386, 2.695, 4.390, 3.306),
)
PAPER_OUTCOME = "the outcome the paper reports (I, II and IV stored, III recognised as I)"


@dataclass(frozen=True)
class Figure:
    key: str  # short id, used as the HTML element id
    title: str  # heading, names the paper's figure it reproduces
    path: Path  # PNG file
    caption: str  # one or two sentences a newcomer understands


def _esc(x) -> str:
    return html.escape("" if x is None else str(x))


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def fmt(x, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and x != x):
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def _table(headers: list[str], rows: list[list]) -> str:
    h = "".join(f"<th>{_esc(c)}</th>" for c in headers)
    body = "".join("<tr>" + "".join(f"<td>{_esc(fmt(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def _explain(text: str) -> str:
    return f"<p class='explain'>{text}</p>"


def similarity_text(a: dict, threshold: float | None) -> str:
    """The similarity as a person should read it: a number for a match, "below T" when none reached T."""
    sim = a.get("similarity")
    if a.get("decision") == "stored" and not sim and threshold is not None:
        return f"below {threshold:.2f}"
    return fmt(sim)


def _verdict(summary: dict) -> str:
    parts = [
        f"recognised <b>{_esc(a['name'])}</b> as <b>{_esc(a.get('matched'))}</b> (similarity {fmt(a.get('similarity'))})"
        if a.get("decision") == "duplicate"
        else f"{_esc(a.get('decision'))} <b>{_esc(a['name'])}</b>"
        for a in summary.get("actions", [])
    ]
    s = "The robot " + ", ".join(parts) + "." if parts else "No action was processed."
    if summary.get("outcome_as_paper") is True:
        s += f" This is {PAPER_OUTCOME}."
    elif summary.get("outcome_as_paper") is False:
        s += f" <span class='warn'>This is NOT {PAPER_OUTCOME}; see the notes below.</span>"
    return s


def demo_tables(summary: dict) -> dict[str, tuple[str, list[str], list[list]]]:
    """The demo's tables that report.html and ``keyclone demo`` both show, by key (learned, storage, table2,
    replay): (title, headers, rows)."""
    acts, st, rp = summary.get("actions", []), summary.get("storage", {}), summary.get("replay", {})
    thr = (summary.get("match") or {}).get("threshold")
    heads = ["action", "source", "frames → key poses", "paper (Table 7)", "decision", "matched", "similarity"]
    rows = [
        [
            a.get("name"),
            a.get("source", ""),
            f"{a.get('frames', '?')} → {a.get('keyposes', '?')}",
            f"250 → {PAPER_TABLE7[a.get('name')]}" if a.get("name") in PAPER_TABLE7 else "–",
            a.get("decision"),
            a.get("matched") or "–",
            similarity_text(a, thr),
            PAPER_EXPECTED.get(a.get("name"), "–"),
        ]
        for a in acts
    ]
    out = {
        "learned": (
            "What the robot learned (Table 7 and the memorization decisions)",
            [*heads, "paper's decision"],
            rows,
        )
    }
    rows = [
        [a.get("name"), a.get("bytes"), a.get("raw_bytes")]
        + [fmt(a["bytes"] / a["raw_bytes"] * 100, 1) + " %" if a.get("bytes") and a.get("raw_bytes") else "–"]
        for a in acts
    ]
    heads = ["action", "bytes stored", "raw counts (12 bytes a frame)", "stored / raw"]
    out["storage"] = ("Storage per action (Table 2)", heads, rows)
    mean = fmt(st.get("bytes_per_action_mean"), 0) + " B (per-joint key-pose tracks: the record a replay decodes)"
    raw = fmt(st.get("raw_counts_bytes_per_action_mean"), 0) + " B (uint16, every frame)"
    rows = [
        ["paper, Table 2 (an action)", "about 3 KB (group IDs)", "about 100 KB"],
        ["this run (mean over stored actions)", mean, raw],
    ]
    out["table2"] = ("Storage per action against the paper's Table 2", ["", "compact form", "motor counts"], rows)
    if rp:
        keys = ("standstills", "tracking_rms_deg", "duration_s", "commands")
        rows = [
            [label, *[(rp.get(k) or {}).get(f) for f in keys]]
            for k, label in (("no_continuous", "without continuous bit"), ("continuous", "with continuous bit"))
        ]
        heads = ["replay", "standstills", "tracking RMS (deg)", "duration (s)", "motor commands"]
        out["replay"] = (f"Replay of Action {rp.get('action', 'I')} from the library (Figures 4 and 7)", heads, rows)
    return out


def _tables(summary: dict) -> str:
    st, rp, tables = summary.get("storage", {}), summary.get("replay", {}), demo_tables(summary)
    thr = (summary.get("match") or {}).get("threshold")
    bad = " bad" if summary.get("outcome_as_paper") is False else ""
    title, heads, rows = tables["learned"]
    out = [f"<h2>{_esc(title)}</h2>", f"<p class='verdict{bad}'>{_verdict(summary)}</p>"]
    out += [f"<p class='warn'>{_esc(note)}</p>" for note in summary.get("outcome_notes", [])]
    out.append(_table(heads, rows))
    out.append(
        _explain(
            "Each action is a few hundred frames of six motor counts; keyclone keeps only its <i>key poses</i> "
            "(the frames needed to redraw the motion by straight lines in time). The robot compares every new "
            "action with those it has stored (longest common subsequence of group IDs, equation 3): at or above "
            f"the threshold{f' ({fmt(thr)})' if thr is not None else ''} it is a <i>duplicate</i> and is not "
            "stored again. The library reports the similarity of the match it found; for an action it stored, "
            "no stored action reached the threshold."
        )
    )
    title, heads, rows = tables["storage"]
    out += [f"<h2>{_esc(title)}</h2>", _table(heads, rows), _table(*tables["table2"][1:])]
    if extra := [f"{k.replace('_', ' ')}: {fmt(st[k])}" for k in ("groups", "db_bytes", "bytes_per_frame") if k in st]:
        out.append(
            _explain(
                "Library: " + _esc("; ".join(extra)) + ". The stored bytes are what the library says an action "
                "costs (its encoding); the raw figure is six uint16 counts for every frame, the paper's 'motor "
                "counts' format without any overhead."
            )
        )
    name = _esc(rp.get("action", "I"))
    if rp:
        title, heads, rows = tables["replay"]
        out += [f"<h2>{_esc(title)}</h2>", _table(heads, rows)]
        out.append(
            _explain(
                "A <i>standstill</i> is an instant in the middle of the action where every motor stopped although "
                "the demonstration kept moving: the jerky replay of the paper's Figure 4. The <i>continuous bit</i> "
                "pushes each goal a little beyond the key pose while the motion goes on, so the motors do not halt "
                "at every key pose (Figure 7). keyclone's replay with the bit (<code>--advance track</code>, the "
                "default) also sends goals on the recorded clock, several a key-pose interval, hence its many more "
                "motor commands; the paper's key-pose-by-key-pose version is <code>--advance joint</code> "
                "(docs/benchmarks/replay.md compares them). Tracking RMS compares the simulated robot's measured "
                "joint angles with the demonstration."
            )
        )
        if rp.get("command"):
            out.append(
                _explain(
                    "The same replay by hand (it starts from the robot's rest pose, so the figures differ a "
                    f"little): <code>{_esc(rp['command'])}</code>"
                )
            )
    if t3 := summary.get("table3"):
        out.append(f"<h2>Key-pose detectors at an equal number of key poses (Table 3, Action {name})</h2>")
        rows = [[r["algorithm"], r["keyposes"], r["error_deg"], PAPER_TABLE3.get(r["algorithm"])] for r in t3]
        out.append(_table(["detector", "key poses", "error (deg, equation 4)", "paper (Table 3, 250 → 100)"], rows))
        out.append(
            _explain(
                "The error is how far, on average over the six joints and every frame, the motion redrawn from "
                "the key poses (straight lines in time) is from the demonstration."
            )
        )
    if t5 := summary.get("table5"):
        out.append(f"<h2>Error added by clustering, per joint (Table 5, Action {name})</h2>")
        rows = [
            ["key poses as stored (without clustering)", *t5["without_clustering"]],
            ["key poses replaced by their group centre (with clustering)", *t5["with_clustering"]],
            *map(list, PAPER_TABLE5),
        ]
        out.append(_table(["error (deg)", *t5["joints"]], rows))
        out.append(
            _explain(
                "Equation 4 per joint: the replayed motion (key poses joined by straight lines in time) against "
                "the demonstration as the PC computed it, before its jitter filter (so the filter's smoothing and "
                f"lag count as error too). Groups are {fmt(t5.get('tolerance_deg'), 0)} degrees wide (largest "
                "joint difference to the group centre). keyclone replays the stored key poses; the group IDs are "
                "what it compares actions by."
            )
        )
    if fb := summary.get("degraded"):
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
.meta{color:#667;font-size:.9em}
.toc{font-size:.9em;margin:.8em 0;line-height:1.8}.toc a{color:#2a5db0;text-decoration:none}
"""


def render_report(
    summary: dict, figures: list[Figure], video: Path | None = None, *, out_dir: Path | None = None
) -> str:
    """The report as one HTML string (figures embedded; video embedded or relative to ``out_dir``)."""
    title = "keyclone demo report"
    cfg = summary.get("config", {})
    rep_name = _esc((summary.get("replay") or {}).get("action", "I"))
    inputs = ", ".join(cfg.get("inputs") or []) or f"built-in demonstrator (seed {cfg.get('seed', 0)})"
    meta = f"keyclone {summary.get('keyclone_version', '?')} · {summary.get('created', '')} · input: {inputs} · "
    meta += f"pace: {cfg.get('pace', '?')} · demo took {fmt(summary.get('elapsed_s'), 1)} s"
    if cfg.get("inputs"):
        who = f"A person recorded with a depth camera ({len(cfg['inputs'])} recordings, one action each) performs the actions"
        paper = ""
    else:
        who = "A person (here: keyclone's built-in demonstrator, a synthetic skeleton) performs four actions"
        paper = " The paper's experiment: Action II is unlike I, III repeats I, IV shares I's later part."
    parts = [
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{title}</title>"
        f"<meta name='viewport' content='width=device-width, initial-scale=1'><style>{_CSS}</style></head><body>",
        f"<h1>{title}</h1>",
        f"<p class='meta'>{_esc(meta)}</p>",
        f"<p>{_esc(who)}. The PC turns each skeleton frame into six upper-body motor counts and sends them over "
        "authenticated UDP to the robot (here: a simulated ROBOTIS-OP2-like humanoid), which copies the motion "
        "live, keeps only the key poses, and stores each action it does not know yet. "
        f"Then it replays Action {rep_name} from its memory.{paper}</p>",
        _tables(summary),
    ]
    if video is not None and Path(video).is_file():
        v = Path(video)
        if v.stat().st_size <= MAX_EMBED_VIDEO_BYTES:
            src = _data_uri(v, "video/mp4")
        else:
            src = str(v.relative_to(out_dir)) if out_dir is not None and v.is_relative_to(out_dir) else v.name
        parts += [
            f"<h2>Video: the robot replays Action {rep_name} beside the demonstration (Figure 14)</h2>",
            f"<figure><video id='video' controls muted loop playsinline preload='auto' src='{src}'></video>"
            "<figcaption>Left: the demonstrator's skeleton as the camera saw it. Right: the simulated robot "
            f"(MuJoCo) replaying Action {rep_name} from the library with the continuous bit. The file is also "
            f"beside this report as <a href='{_esc(v.name)}'>{_esc(v.name)}</a>.</figcaption></figure>",
        ]
    parts.append("<h2>Figures</h2>")
    parts += [
        f"<figure id='{_esc(f.key)}'><h3>{_esc(f.title)}</h3><img class='fig' src='{_data_uri(Path(f.path), 'image/png')}' "
        f"alt='{_esc(f.title)}'><figcaption>{_esc(f.caption)}</figcaption></figure>"
        for f in figures
    ]
    parts.append(
        "<p class='meta'>Reproduce: <code>keyclone demo --out DIR</code> (or <code>make demo</code>). "
        "The same numbers are in <code>summary.json</code> beside this file.</p></body></html>"
    )
    return _with_contents("\n".join(parts))


def _with_contents(page: str) -> str:
    """Give every <h2> an id and put a list of links to them after the introduction."""
    links = []

    def anchor(m):
        links.append(f"<a href='#s{len(links)}'>{m.group(1)}</a>")
        return f"<h2 id='s{len(links) - 1}'>{m.group(1)}</h2>"

    page = re.sub(r"<h2>(.*?)</h2>", anchor, page)
    i = page.find("</p>", page.find("</p>", page.find("<h1>")) + 4) + 4  # after the meta line and the introduction
    return page[:i] + "<nav class='toc'>Contents: " + " · ".join(links) + "</nav>" + page[i:]


def write_report(out_html: str | Path, summary: dict, figures: list[Figure], video: Path | None = None) -> Path:
    out = Path(out_html)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_report(summary, figures, video, out_dir=out.parent), encoding="utf-8")
    return out
