"""The self-contained HTML report of a comparison (``isp compare --report FILE.html``).

One file an engineer can send to a colleague: the comparison table, the
requirements, the run health, the base motion's statistics, every figure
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
from typing import Any

from ..params import AXES
from .record import HTML_ID

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 80em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; margin-top: 2em; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
table { border-collapse: collapse; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }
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


def html_report(payload: dict[str, Any], table: str, figures: dict[str, bytes],
                record: dict[str, Any], not_drawn: dict[str, str] | None = None) -> str:
    """The report as one HTML document (see the module docstring).

    Parameters
    ----------
    payload : the comparison's JSON object (``isp compare --json``).
    table : the comparison as text (what ``isp compare`` prints).
    figures : PNG bytes by file name.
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
        "<h2>Comparison</h2>", f"<pre>{_e(table)}</pre>",
        "<h2>Requirements</h2>", _requirements_section(payload.get("requirements", [])),
        "<h2>Run health</h2>", _health_section(payload),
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
