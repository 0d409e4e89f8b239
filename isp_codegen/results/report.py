"""The self-contained HTML report of a comparison (``isp compare --report FILE.html``).

One file an engineer can send to a colleague: the comparison's tables (the text
``isp compare`` prints, each of its grids an HTML ``<table>`` that wraps to the page),
the requirements, the run health, the fuzzy layer's usage, the base motion's
statistics, every figure the run drew (fuzzy_usage.png and gimbal_beside.png too)
embedded as a base64 PNG (``<img src="data:image/png;base64,...">``, nothing
fetched from anywhere), and the record of what produced it (the command line,
the configuration as TOML, the versions), also as JSON in
``<script type="application/json" id="isp-record">`` so that
``isp compare --from-record FILE.html`` reruns it.
"""
from __future__ import annotations

import base64
import html
import json
import math
import re
from typing import Any

from ..params import AXES
from .record import HTML_ID

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 80em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; margin-top: 2em; }
pre { background: #f6f6f6; padding: 0.8em; white-space: pre-wrap; font-size: 0.85em; }
table { border-collapse: collapse; font-size: 0.9em; max-width: 100%; margin: 0.6em 0; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right;
         overflow-wrap: anywhere; }
th { white-space: normal; background: #f3f3f3; }
td:first-child, th:first-child { text-align: left; }
.bad { color: #a00; font-weight: bold; } .good { color: #070; }
figure { margin: 1.5em 0; } img { max-width: 100%; border: 1px solid #ddd; }
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _table(head: list[str], rows: list[list[str]]) -> str:
    out = ["<table>", "<tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    out += ["<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows]
    return "\n".join(out + ["</table>"])


#: A grid's rule line: runs of dashes, one per column, two spaces apart (``tables.grid``).
_RULE = re.compile(r"^-+(  -+)*$")


def _spans(rule: str) -> list[tuple[int, int]]:
    return [m.span() for m in re.finditer(r"-+", rule)]


def _is_row(line: str, spans: list[tuple[int, int]]) -> bool:
    """A row of the grid: no longer than it, nothing in the gaps between its columns."""
    if not line.strip() or len(line) > spans[-1][1]:
        return False
    gaps = [(end, start) for (_, end), (start, _) in zip(spans, spans[1:])]
    return all(not line[a:b].strip() for a, b in gaps)


def text_tables(text: str) -> str:
    """The text of ``isp compare`` as HTML: each grid (a header line, a rule of dashes, its
    rows) a ``<table>``, every other line a paragraph. Nothing scrolls sideways."""
    lines = text.splitlines()
    out: list[str] = []
    para: list[str] = []

    def flush() -> None:
        if para:
            out.append("<p>" + "<br>".join(_e(p.strip()) for p in para) + "</p>")
            para.clear()

    i = 0
    while i < len(lines):
        line = lines[i]
        if i + 1 < len(lines) and _RULE.match(lines[i + 1].rstrip()) and line.strip():
            flush()
            spans = _spans(lines[i + 1])
            # The last column runs to the line's end (a grid strips trailing blanks).
            cut = [(a, b) for a, b in spans[:-1]] + [(spans[-1][0], None)]
            head = [line[a:b].strip() for a, b in cut]
            rows = []
            i += 2
            while i < len(lines) and _is_row(lines[i], spans):
                cells = [_e(lines[i][a:b].strip()) for a, b in cut]
                if lines[i][:1] == " ":   # an indented row (the paper's under ours) stays so
                    cells[0] = "&emsp;" + cells[0]
                rows.append(cells)
                i += 1
            out.append(_table(head, rows))
            continue
        if line.strip():
            para.append(line)
        else:
            flush()
        i += 1
    flush()
    return "\n".join(out)


def _without(text: str, blocks: list[list[str]]) -> str:
    """``text`` with each block of lines (as it prints them) taken out, where it is found."""
    for block in blocks:
        chunk = "\n".join(block)
        if block and chunk in text:
            text = text.replace(chunk + "\n", "", 1)
    return text


def _fuzzy_section(payload: dict[str, Any]) -> str:
    """Each fuzzy run's time shares of s per set and joint, sigma's growth and f's change."""
    from ..analysis.figures import F_CHANGE_WORDS

    parts = []
    for name, entry in payload.get("controllers", {}).items():
        usage = entry.get("fuzzy_usage")
        if not usage:
            continue
        gains = (entry.get("health") or {}).get("gains") or {}
        rows = []
        for joint, u in usage["joints"].items():
            g = gains.get(f"sigma[{joint}]")
            trend = "-" if g is None else (f"{100 * g['growth_share']:+.2g}% ("
                                           + ("still growing" if g["growing"] else "level") + ")")
            rows.append([_e(joint), *(f"{100 * u['set_share'][k]:.1f}" for k in usage["sets"]),
                         f"{100 * u['linear_share']:.1f}", f"{100 * u['saturated_share']:.1f}",
                         f"{u['max_abs_s']:.3g}",
                         f"{u['sigma_start']:.3g} &rarr; {u['sigma_end']:.3g}", trend])
        parts.append(f"<p>{_e(name)}: time share of s in each fuzzy set [%], and the adaptive "
                     f"gain sigma (its growth over the end of the run as a share of a + sigma, "
                     f"as the run health judges it).</p>")
        parts.append(_table(["joint", *usage["sets"], "linear region", "saturated",
                             "max |s| [rad/s]", "sigma start → end [N m s/rad]",
                             "sigma growth"], rows))
        diagonal = ", ".join(f"{joint} {usage['f_end'][i][i]:.4g}"
                             for i, joint in enumerate(usage["joints"]))
        parts.append(f"<p>{_e(F_CHANGE_WORDS)} {usage['f_max_change']:.3g} (its diagonal at "
                     f"the end: {_e(diagonal)}).</p>")
    return "\n".join(parts) or "<p>No fuzzy controller flown.</p>"


def _deg(x: float) -> str:
    return f"{math.degrees(x):.3g}"


def _health_section(payload: dict[str, Any]) -> str:
    parts = []
    problems = payload.get("problems", [])
    if problems:
        parts.append("<ul>" + "".join(f'<li class="bad">{_e(m)}</li>' for m in problems)
                     + "</ul>")
    else:
        parts.append('<p class="good">No problem found.</p>')
    notes = [n["message"] for entry in payload["controllers"].values()
             for n in (entry.get("health") or {}).get("notes", [])]
    if notes:   # what a law does by design (smc's switching), said once
        parts.append("<ul>" + "".join(f"<li>{_e(m)}</li>" for m in notes) + "</ul>")
    rows = []
    for name, entry in payload["controllers"].items():
        health = entry.get("health")
        if not health:
            continue
        for axis, j in health["joints"].items():   # the gimbal's joints, state order
            share = "-" if j["at_limit_share"] is None else f"{100 * j['at_limit_share']:.3g}"
            hf = "-" if j["torque_hf_share"] is None else f"{100 * j['torque_hf_share']:.3g}"
            lo, hi = j["range_rad"]
            rows.append([_e(f"{name} {axis}"), share, hf, f"{j['switching_rate_hz']:.3g}",
                         _e(j["oscillation"] or "-"),
                         f"{_deg(j['q_ref_min_rad'])}..{_deg(j['q_ref_max_rad'])}",
                         f"{_deg(j['q_min_rad'])}..{_deg(j['q_max_rad'])}",
                         f"{_deg(lo)}..{_deg(hi)}"])
    if rows:
        parts.append(_table(["controller, joint", "at torque limit [%]", "power above cutoff [%]",
                             "swings [1/s]", "oscillation", "reference [deg]", "joint [deg]",
                             "assumed range [deg]"], rows))
    gains = []
    for name, entry in payload["controllers"].items():
        for gain, g in ((entry.get("health") or {}).get("gains") or {}).items():
            if g["growing"] or gain.startswith("sigma"):
                gains.append([_e(f"{name} {gain}"), f"{g['start']:.3g}", f"{g['end']:.3g}",
                              f"{100 * g['growth_share']:.3g}",
                              '<span class="bad">still growing</span>' if g["growing"] else "level"])
    if gains:
        parts.append("<p>Adaptive gains (sigma always, f where it grows): growth over the "
                     "last part of the run, as a share of the gain.</p>")
        parts.append(_table(["gain", "start", "end", "growth over the window [%]", "trend"],
                            gains))
    return "\n".join(parts)


def _base_motion_section(stats: dict[str, Any] | None) -> str:
    if not stats:
        return "<p>No run completed: no statistics.</p>"
    rows = []
    attitude = stats.get("attitude_rad")
    if attitude is not None:
        for what in ("rms", "peak"):
            rows.append([f"attitude {what} [deg]", *(_deg(attitude[what][a]) for a in AXES)])
    for what in ("rms", "peak"):
        rows.append([f"rate {what} [deg/s]", *(_deg(stats["rate_rad_s"][what][c]) for c in "pqr")])
    # The base's own attitude (ZYX Euler angles of B) and rates, whatever the gimbal's joints.
    out = _table(["base", "roll / p", "pitch / q", "yaw / r"], rows)
    sea = stats.get("sea")
    if sea is not None and sea["steepness"] > 0:
        out += (f"<p>Sea: Hs {sea['hs_m']:g} m, Tp {sea['tp_s']:g} s; steepness Hs/L_p = "
                f"1/{1 / sea['steepness']:.3g}. The hull follows the wave slope: equally steep "
                f"seas move it alike.</p>")
    return out


def _requirements_section(entries: list[dict[str, Any]]) -> str:
    if not entries:
        return "<p>None given (<code>--require NAME=VALUE</code>).</p>"
    rows = []
    for r in entries:
        value = "-" if r["value"] is None else f"{r['value']:.3g}"
        state = '<span class="good">met</span>' if r["met"] else \
            f'<span class="bad">not met</span> ({_e(r.get("why", ""))})'
        rows.append([_e(r["controller"]), _e(r["name"]), value, f"{r['limit']:g}", _e(r["unit"]),
                     state])
    return _table(["controller", "requirement", "value", "bound", "unit", ""], rows)


def _own_sections(payload: dict[str, Any]) -> list[list[str]]:
    """The blocks of the printed table that the report shows in its own sections."""
    from ..analysis.fuzzy_usage import format_usage
    from .tables import base_motion_lines, health_lines

    every = payload.get("controllers", {})
    blocks = [format_usage(name, f["fuzzy_usage"]) for name, f in every.items()
              if f.get("fuzzy_usage")]
    health = {n: f["health"] for n, f in every.items() if f.get("health")}
    if health:
        blocks.append(health_lines(health))
    if payload.get("base_motion"):
        blocks.append(base_motion_lines(payload["base_motion"]))
    return blocks


def html_report(payload: dict[str, Any], table: str, figures: dict[str, bytes],
                record: dict[str, Any], not_drawn: dict[str, str] | None = None) -> str:
    """The report as one HTML document (see the module docstring).

    Parameters
    ----------
    payload : the comparison's JSON object (``isp compare --json``).
    table : the comparison as text (what ``isp compare`` prints): its grids become
        ``<table>`` elements; the health, fuzzy usage and base motion it prints are
        shown in their own sections instead.
    figures : PNG bytes by file name, every figure the run drew.
    record : what produced it (:mod:`isp_codegen.results.record`).
    not_drawn : figure file -> why it could not be drawn (said in the report in its place).
    """
    status = payload.get("exit_status", 0)
    verdict = ("every controller ran and every requirement holds" if status == 0 else
               "a controller diverged or a requirement is not met")
    diverged = payload.get("diverged", {})
    record_json = json.dumps(record, indent=1, allow_nan=False).replace("</", "<\\/")
    figure_html = []
    for name, data in figures.items():
        encoded = base64.b64encode(data).decode("ascii")
        figure_html.append(f'<figure><img alt="{_e(name)}" src="data:image/png;base64,{encoded}">'
                           f"<figcaption>{_e(name)}</figcaption></figure>")
    for name, why in (not_drawn or {}).items():
        figure_html.append(f'<p class="bad">{_e(name)} could not be drawn: {_e(why)}.</p>')
    if not figures and not not_drawn:
        figure_html.append("<p>No controller completed: no figures.</p>")
    body = [
        f"<h1>isp compare: {_e(payload['motion'])}, {payload['duration_s']:g} s</h1>",
        f'<p class="{"good" if status == 0 else "bad"}">Exit status {status}: {_e(verdict)}.</p>',
        *(f'<p class="bad">{_e(name)} diverged: {_e(why)}</p>' for name, why in diverged.items()),
        "<h2>Comparison</h2>", text_tables(_without(table, _own_sections(payload))),
        "<h2>Requirements</h2>", _requirements_section(payload.get("requirements", [])),
        "<h2>Run health</h2>", _health_section(payload),
        "<h2>Fuzzy layer's usage</h2>", _fuzzy_section(payload),
        "<h2>Base motion</h2>", _base_motion_section(payload.get("base_motion")),
        "<h2>Figures</h2>", *figure_html,
        "<h2>What produced it</h2>",
        f"<p><code>{_e(record['command_line'])}</code> with the configuration below; "
        f"{_e(record['tool']['name'])} {_e(record['tool']['version'])}, generated code "
        f"{_e(record['generated']['stamp'])}. Rerun it: "
        f"<code>isp compare --from-record THIS_FILE.html</code>.</p>",
        f"<pre>{_e(json.dumps(record['motion'], indent=1))}</pre>",
        f"<pre>{_e(record['config_toml'])}</pre>",
        f"<pre>{_e(json.dumps(record['versions'], indent=1))}</pre>",
        f'<script type="application/json" id="{HTML_ID}">{record_json}</script>',
    ]
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>isp compare: {_e(payload['motion'])}</title>\n<style>{_STYLE}</style>\n"
            "</head>\n<body>\n" + "\n".join(body) + "\n</body>\n</html>\n")
