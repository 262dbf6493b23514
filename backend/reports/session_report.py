"""The report of one fitting session: an HTML page that prints to PDF from a browser, offline.

Sections: the session (patient, operator, strategy, board, outcome), the force of each joint
against the target over time, the joint positions with their references, the per-joint metric
table, the events and every parameter. The charts are inline SVG (backend/reports/svg.py),
styles are inline, nothing is fetched.
"""

from __future__ import annotations

import datetime as dt
import json
from html import escape
from typing import Any

import numpy as np

from backend.reports.svg import PALETTE, Series, line_chart
from backend.storage.samples import SampleBlock
from backend.storage.session_metrics import feedback_n
from device.frames import N_JOINTS

CSS = """
body{font:13px/1.4 system-ui,-apple-system,'Segoe UI',sans-serif;color:#222;margin:24px;
max-width:760px}
h1{font-size:20px;margin:0 0 4px}h2{font-size:15px;margin:18px 0 6px;border-bottom:1px solid #ccc}
table{border-collapse:collapse;width:100%;margin:4px 0}
td,th{border:1px solid #ddd;padding:2px 6px;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums}
.meta td:first-child{width:30%;color:#555}.chart{display:block;margin:6px 0;max-width:100%;
height:auto}.chart .frame{fill:none;stroke:#999}.chart .grid{stroke:#eee}
.chart .ln{fill:none;stroke-width:1.2}.chart text{font-size:10px;fill:#333}
.chart .t{font-size:12px;font-weight:600}.chart .yt{text-anchor:end}.chart .xt,.chart .xl{
text-anchor:middle}.chart .yl{text-anchor:middle}.small{color:#666;font-size:11px}
@media print{body{margin:0}.chart,table.meta{break-inside:avoid}h2{break-after:avoid}}
@page{size:A4;margin:14mm}
"""
METRIC_COLUMNS = (
    ("joint", "joint", 0), ("contacted", "contact", None),
    ("time_to_contact_s", "to contact s", 2), ("settling_time_s", "settling s", 2),
    ("overshoot_pct", "overshoot %", 1), ("rmse_n", "RMSE N", 3),
    ("rmse_contact_n", "RMSE from contact N", 3), ("f_ss_n", "F ss N", 2),
    ("peak_n", "peak N", 2), ("fit_time_s", "fit s", 2),
)


def _cell(value: Any, digits: int | None = None) -> str:
    if value is None:
        return "<td class=num>—</td>"
    if isinstance(value, bool):
        return f"<td>{'yes' if value else 'no'}</td>"
    if isinstance(value, int | float):
        text = f"{value:.{digits}f}" if digits is not None else f"{value:g}"
        return f"<td class=num>{text}</td>"
    return f"<td>{escape(str(value))}</td>"


def _when(iso: str | None) -> str:
    if not iso:
        return "—"
    t = dt.datetime.fromisoformat(iso)
    return t.strftime("%Y-%m-%d %H:%M:%S UTC")


def _meta(s: dict[str, Any], duration_s: float | None) -> str:
    rows = [
        ("Patient", s.get("patient") or "—"), ("Operator", s.get("operator")),
        ("Strategy", str(s.get("strategy", "")).upper()),
        ("Target force", f"{s.get('target_n', 0):g} N"),
        ("Training", "yes (simulator)" if s.get("training") else "no (clinical)"),
        ("Board", f"{s.get('board_kind') or '—'} {s.get('board_id') or ''}".strip()),
        ("Started", _when(s.get("started_at"))), ("Ended", _when(s.get("ended_at"))),
        ("Outcome", s.get("outcome") or "in progress"),
        ("Time to fit all joints", f"{s['fit_time_s']:.2f} s" if s.get("fit_time_s") is not None
         else "—"),
        ("Recorded", f"{s.get('sample_count', 0)} samples"
         + (f" over {duration_s:.1f} s" if duration_s is not None else "")),
    ]
    body = "".join(f"<tr><td>{escape(k)}</td><td>{escape(str(v))}</td></tr>" for k, v in rows)
    return f"<table class=meta>{body}</table>"


def _force_charts(block: SampleBlock, t: np.ndarray, target_n: float) -> str:
    out = []
    target = block.target_n.astype(np.float64)
    for j in range(1, N_JOINTS + 1):
        f = feedback_n(block, j)
        out.append(line_chart(
            [Series(f"joint {j} force", t, f, PALETTE[j - 1]),
             Series("target", t, target, "#555", "5 3")],
            title=f"Joint {j}: contact force (min of its sensors) and target {target_n:g} N",
            y_label="force (N)", height=170, y_min=min(0.0, float(np.nanmin(f, initial=0.0))),
        ))
    return "".join(out)


def _position_chart(block: SampleBlock, t: np.ndarray) -> str:
    series = []
    for j in range(N_JOINTS):
        series.append(Series(f"θ{j + 1}", t, block.angle_deg[:, j].astype(np.float64),
                             PALETTE[j]))
        series.append(Series(f"ref {j + 1}", t, block.cmd_deg[:, j].astype(np.float64),
                             PALETTE[j], "4 3"))
    return line_chart(series, title="Joint angles (solid) and references (dashed)",
                      y_label="angle (deg)", height=230)


def _metrics(joints: list[dict[str, Any]]) -> str:
    head = "".join(f"<th>{escape(label)}</th>" for _, label, _ in METRIC_COLUMNS)
    body = "".join("<tr>" + "".join(_cell(j.get(key), d) for key, _, d in METRIC_COLUMNS)
                   + "</tr>" for j in joints)
    if not joints:
        body = f"<tr><td colspan={len(METRIC_COLUMNS)}>no metrics (the fit did not start)</td></tr>"
    return f"<table><tr>{head}</tr>{body}</table>"


def _events(events: list[dict[str, Any]], started_at: str | None) -> str:
    t0 = dt.datetime.fromisoformat(started_at) if started_at else None
    rows = []
    for e in events:
        detail = e.get("detail") or {}
        when = dt.datetime.fromisoformat(e["t"])
        rel = f"{(when - t0).total_seconds():.2f}" if t0 else ""
        message = detail.get("message") if isinstance(detail, dict) else None
        rows.append(f"<tr><td class=num>{rel}</td><td>{escape(e['action'])}</td>"
                    f"<td>{escape(e['actor'])}</td><td>{escape(str(message or ''))}</td></tr>")
    body = "".join(rows) or "<tr><td colspan=4>no events</td></tr>"
    return f"<table><tr><th>s</th><th>event</th><th>by</th><th>what</th></tr>{body}</table>"


def _flatten(prefix: str, value: Any, out: list[tuple[str, Any]]) -> None:
    if isinstance(value, dict):
        for k in sorted(value):
            _flatten(f"{prefix}.{k}" if prefix else str(k), value[k], out)
    else:
        out.append((prefix, value))


def _params(params: dict[str, Any], limits: dict[str, Any]) -> str:
    items: list[tuple[str, Any]] = []
    _flatten("params", params, items)
    _flatten("limits", limits, items)
    body = "".join(f"<tr><td>{escape(k)}</td><td>{escape(json.dumps(v))}</td></tr>"
                   for k, v in items)
    return f"<table class=params><tr><th>parameter</th><th>value</th></tr>{body}</table>"


def render(session: dict[str, Any], block: SampleBlock) -> str:
    """The report page of ``session`` (as ``sessions.get_session`` gives it) over its samples."""
    t = block.t_s - float(session.get("loop_t0_s") or 0.0)
    duration = float(t[-1] - t[0]) if len(block) > 1 else None
    title = f"Fitting session {session['id']}"
    if session.get("patient"):
        title += f" — patient {session['patient']}"
    if len(block):
        charts = (_force_charts(block, t, float(session.get("target_n") or 0.0))
                  + "<h2>Positions</h2>" + _position_chart(block, t))
    else:
        charts = "<p>No samples were recorded.</p>"
    return (
        "<!doctype html><html lang=en><head><meta charset=utf-8>"
        f"<title>{escape(title)}</title><style>{CSS}</style></head><body>"
        f"<h1>{escape(title)}</h1><p class=small>ShieldCare session report, made "
        f"{dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}. Print this page to save it "
        "as PDF.</p>"
        f"{_meta(session, duration)}<h2>Force tracking</h2>{charts}"
        f"<h2>Metrics per joint</h2>{_metrics(session.get('joints') or [])}"
        "<p class=small>Measured forces; each joint's feedback is the smaller of its two "
        "sensors (joint 4: its one sensor). Overshoot: eq. 9; RMSE: eq. 8 over the steady "
        "window; times in s (docs/STORAGE.md).</p>"
        f"<h2>Events</h2>{_events(session.get('events') or [], session.get('started_at'))}"
        f"<h2>Parameters</h2>{_params(session.get('params') or {}, session.get('limits') or {})}"
        "</body></html>"
    )
