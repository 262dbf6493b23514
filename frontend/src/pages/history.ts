// History: fitting sessions with filters, a session's details, its printable report, its
// samples as CSV, and a patient's trend over their sessions. #/history/<patient> opens it
// filtered to that patient. Clinical sessions only unless "Kind" asks for training ones.

import { API, ApiError, get, type Patient } from "../api";
import type { Page } from "../app";
import { lineChart } from "../charts";
import { field, fill, h, messageLine } from "../dom";
import { num, when } from "../format";

interface SessionRow {
  id: number;
  patient: string | null;
  operator: string | null;
  strategy: string;
  target_n: number;
  training: boolean;
  board_kind: string | null;
  started_at: string;
  ended_at: string | null;
  outcome: string | null;
  fit_time_s: number | null;
  sample_count: number | null;
}

interface TrendRow {
  id: number;
  started_at: string;
  strategy: string;
  outcome: string | null;
  overshoot_pct_mean: number | null;
  overshoot_pct_max: number | null;
  rmse_n_mean: number | null;
  fit_time_s: number | null;
}

const PAGE = 25;
const OUTCOMES = ["fitted", "retracted", "aborted", "fault"];

const OUTCOME_WORDS: Record<string, string> = {
  fitted: "fitted", retracted: "retracted before fitted", aborted: "aborted", fault: "fault",
};

const METRIC_LABELS: [string, string, number][] = [
  ["time_to_contact_s", "time to contact, s", 2],
  ["settling_time_s", "settling time, s", 2],
  ["f_ss_n", "steady force, N", 2],
  ["f_max_n", "max force, N", 2],
  ["overshoot_pct", "overshoot, %", 1],
  ["rmse_n", "RMSE, N", 3],
  ["fit_time_s", "fit time, s", 2],
];

export const historyPage: Page = (root, _ctx, arg) => {
  const msg = messageLine();
  const patientIn = h("input", { id: "hist-patient", list: "hist-patients", value: arg || "",
    autocapitalize: "characters" });
  const patientList = h("datalist", { id: "hist-patients" });
  const outcomeSel = h("select", { id: "hist-outcome" }, h("option", { value: "" }, "any"),
    OUTCOMES.map((o) => h("option", { value: o }, OUTCOME_WORDS[o])));
  const strategySel = h("select", { id: "hist-strategy" }, h("option", { value: "" }, "any"),
    ["favic", "avic", "cic"].map((s) => h("option", { value: s }, s.toUpperCase())));
  const sinceIn = h("input", { id: "hist-since", type: "date" });
  const untilIn = h("input", { id: "hist-until", type: "date" });
  // clinical history by default: training sessions (virtual patients) are shown only on demand
  const trainingSel = h("select", { id: "hist-training" },
    h("option", { value: "false" }, "care sessions (clinical)"),
    h("option", { value: "true" }, "training sessions"),
    h("option", { value: "" }, "all, care and training"));
  trainingSel.value = "false";
  const apply = h("button", { type: "submit", class: "btn primary" }, "Show");
  const filters = h("form", { class: "filters", "aria-label": "Filter the sessions" },
    field("Patient", patientIn), patientList, field("Outcome", outcomeSel),
    field("Strategy", strategySel), field("From", sinceIn), field("To", untilIn),
    field("Kind", trainingSel),
    h("div", { class: "filter-go" }, apply));
  const tbody = h("tbody");
  const total = h("p", { class: "hint", id: "hist-total", "aria-live": "polite" });
  const prev = h("button", { type: "button", class: "btn" }, "Newer");
  const next = h("button", { type: "button", class: "btn" }, "Older");
  const detail = h("section", { id: "session-detail", class: "card", hidden: true,
    "aria-labelledby": "detail-title" });
  const trend = h("section", { id: "trend", class: "card", hidden: true,
    "aria-labelledby": "trend-title" });
  root.append(
    h("section", { class: "card", "aria-labelledby": "history-title" },
      h("h1", { id: "history-title" }, "History"), filters, msg.el,
      h("table", { class: "table", id: "sessions-table" },
        h("caption", { class: "sr-only" }, "Fitting sessions, newest first"),
        h("thead", {}, h("tr", {}, ["Started", "Patient", "Strategy", "Target", "Outcome",
          "Fit time", "Operator", ""].map((c) => h("th", { scope: "col" }, c)))),
        tbody),
      h("div", { class: "row spread" }, total, h("div", { class: "row" }, prev, next))),
    trend, detail);

  get<Patient[]>("/patients?limit=1000").then((ps) => fill(patientList,
    ps.map((p) => h("option", { value: p.identifier }, p.name))), () => undefined);

  let offset = 0;
  let trendPlot: { destroy(): void } | null = null;
  let again = 0; // while a session shown is still in progress, the list reloads itself

  function query(): string {
    const q = new URLSearchParams();
    if (patientIn.value.trim()) q.set("patient", patientIn.value.trim());
    if (outcomeSel.value) q.set("outcome", outcomeSel.value);
    if (strategySel.value) q.set("strategy", strategySel.value);
    if (sinceIn.value) q.set("since", new Date(`${sinceIn.value}T00:00:00`).toISOString());
    if (untilIn.value) q.set("until", new Date(`${untilIn.value}T23:59:59`).toISOString());
    if (trainingSel.value) q.set("training", trainingSel.value);
    q.set("limit", String(PAGE));
    q.set("offset", String(offset));
    return q.toString();
  }

  async function load(quiet = false): Promise<void> {
    window.clearTimeout(again);
    if (!quiet) msg.clear();
    try {
      const r = await get<{ sessions: SessionRow[]; total: number }>(`/sessions?${query()}`);
      draw(r.sessions, r.total);
      if (r.sessions.some((s) => !s.outcome)) again = window.setTimeout(() => void load(true), 2000);
      if (quiet) return;
    } catch (e) {
      const err = e as ApiError;
      fill(tbody);
      total.textContent = "";
      msg.error(err.status === 404 ? "The session history is not available on this service yet."
        : err.message);
    }
    void loadTrend();
  }

  function draw(rows: SessionRow[], count: number): void {
    fill(tbody, rows.length ? rows.map((s) => h("tr", { "data-session": s.id,
      "data-outcome": s.outcome ?? "" },
      h("td", {}, when(s.started_at)),
      h("td", {}, s.patient ?? "—", s.training ? h("span", { class: "tag" }, "training") : null),
      h("td", {}, s.strategy.toUpperCase()),
      h("td", {}, `${num(s.target_n, 1)} N`),
      h("td", { class: `outcome ${s.outcome ?? "open"}` },
        s.outcome ? OUTCOME_WORDS[s.outcome] ?? s.outcome : "in progress"),
      h("td", {}, s.fit_time_s === null ? "—" : `${num(s.fit_time_s, 1)} s`),
      h("td", {}, s.operator ?? "—"),
      h("td", { class: "actions" },
        h("button", { type: "button", class: "btn small", onclick: () => void showDetail(s.id),
          "aria-label": `Details of session ${s.id}` }, "Details"),
        h("a", { class: "btn small", href: `${API}/sessions/${s.id}/report`, target: "_blank",
          rel: "noopener", "aria-label": `Report of session ${s.id} (opens a new tab)` }, "Report"),
        h("a", { class: "btn small", href: `${API}/sessions/${s.id}/samples?format=csv`,
          download: `session-${s.id}.csv`, "aria-label": `Samples of session ${s.id} as CSV` },
          "CSV"))))
      : h("tr", {}, h("td", { colspan: 8 }, "No session matches.")));
    total.textContent = count ? `Sessions ${offset + 1}–${offset + rows.length} of ${count}`
      : "No session.";
    prev.disabled = offset === 0;
    next.disabled = offset + rows.length >= count;
  }

  async function showDetail(id: number): Promise<void> {
    try {
      const d = await get<Record<string, unknown>>(`/sessions/${id}`);
      const joints = (d.joints ?? []) as Record<string, unknown>[];
      const evs = (d.events ?? []) as Record<string, unknown>[];
      fill(detail,
        h("div", { class: "row spread" },
          h("h2", { id: "detail-title" }, `Session ${id}`),
          h("div", { class: "row" },
            h("a", { class: "btn", href: `${API}/sessions/${id}/report`, target: "_blank",
              rel: "noopener" }, "Open the report"),
            h("a", { class: "btn", href: `${API}/sessions/${id}/samples?format=csv`,
              download: `session-${id}.csv` }, "Download CSV"),
            h("button", { type: "button", class: "btn",
              onclick: () => { detail.hidden = true; } }, "Close"))),
        h("p", {}, `${String(d.patient ?? "—")} · ${String(d.strategy ?? "").toUpperCase()} · ` +
          `target ${num(d.target_n as number, 1)} N · ${String(d.outcome ?? "in progress")} · ` +
          `${when(d.started_at as string)}`),
        joints.length ? h("table", { class: "table" },
          h("caption", {}, "Each joint"),
          h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "joint"),
            METRIC_LABELS.map(([, label]) => h("th", { scope: "col" }, label)))),
          h("tbody", {}, joints.map((m, i) => h("tr", {},
            h("td", {}, String(m.joint ?? i + 1)),
            METRIC_LABELS.map(([k, , digits]) => h("td", {}, num(m[k] as number, digits)))))))
          : h("p", {}, "No joint metrics (the fit did not reach contact)."),
        evs.length ? h("details", {}, h("summary", {}, `Events (${evs.length})`),
          h("ol", { class: "events" }, evs.map((e) => h("li", {},
            h("span", { class: "ev-kind" }, String(e.kind ?? "")), " ",
            String(e.message ?? ""))))) : null,
        d.params ? h("details", {}, h("summary", {}, "Controller parameters"),
          h("pre", {}, JSON.stringify(d.params, null, 2))) : null);
      detail.hidden = false;
      detail.scrollIntoView({ block: "nearest" });
    } catch (e) {
      msg.error((e as ApiError).message);
    }
  }

  async function loadTrend(): Promise<void> {
    const id = patientIn.value.trim();
    trendPlot?.destroy();
    trendPlot = null;
    if (!id) {
      trend.hidden = true;
      return;
    }
    try {
      const t = await get<{ patient: Record<string, unknown>; sessions: TrendRow[] }>(
        `/patients/${encodeURIComponent(id)}/trend`);
      const rows = t.sessions.filter((s) => s.started_at).sort((a, b) =>
        a.started_at.localeCompare(b.started_at));
      const plotEl = h("div", { class: "plot", role: "img",
        "aria-label": `Overshoot and RMSE of ${id}'s sessions over time` });
      fill(trend, h("h2", { id: "trend-title" }, `Trend of ${String(t.patient?.name ?? id)}`),
        rows.length >= 1 ? plotEl : h("p", {}, "No session yet."),
        h("p", { class: "hint" }, `${rows.length} session(s): overshoot (mean and max of the ` +
          "four joints, %) and force error (RMSE, N)."));
      trend.hidden = false;
      if (rows.length) {
        const x = rows.map((r) => Date.parse(r.started_at) / 1000);
        trendPlot = lineChart(plotEl, x, [
          { label: "overshoot mean, %", values: rows.map((r) => r.overshoot_pct_mean), stroke: "#1f5fa8" },
          { label: "overshoot max, %", values: rows.map((r) => r.overshoot_pct_max), stroke: "#d62828" },
          { label: "RMSE, N", values: rows.map((r) => r.rmse_n_mean), stroke: "#2e9b4e", scale: "y2" },
        ], { width: Math.max(320, trend.clientWidth - 40), height: 240, xLabel: "session date",
          yLabel: "overshoot, %", y2Label: "RMSE, N" });
      }
    } catch (e) {
      const err = e as ApiError;
      fill(trend, h("h2", { id: "trend-title" }, `Trend of ${id}`),
        h("p", {}, err.status === 404 ? `No trend for ${id} (unknown patient, or the history ` +
          "is not available on this service yet)." : err.message));
      trend.hidden = false;
    }
  }

  filters.addEventListener("submit", (ev) => {
    ev.preventDefault();
    offset = 0;
    void load();
  });
  trainingSel.addEventListener("change", () => { offset = 0; void load(); });
  prev.addEventListener("click", () => { offset = Math.max(0, offset - PAGE); void load(); });
  next.addEventListener("click", () => { offset += PAGE; void load(); });
  void load();
  return () => {
    window.clearTimeout(again);
    trendPlot?.destroy();
  };
};
