// Strategy comparison (the paper's Fig. 7 and 8 in the browser): POST /training/compare runs
// CIC, AVIC and FAVIC on one virtual patient offline (in the service's low-priority worker,
// never in the control loop); each joint's force of every strategy overlaid on one uPlot with
// the target, and the metric table per joint and strategy.

import uPlot from "uplot";
import { ApiError, post, trainingScenarios as scenarios } from "../api";
import type { Ctx } from "../app";
import { compareChartOptions } from "../charts";
import { field, fill, h, messageLine } from "../dom";
import { atLeast, num } from "../format";
import {
  best, COMPARE_METRICS, overlay, STRATEGY_COLOURS, type CompareResult,
} from "../training";

const CHART_H = 230;
const STRATEGIES = ["cic", "avic", "favic"];
/** The metrics where lower is better (peak is not: it should be at the target). */
const LOWER_BETTER = new Set(["overshoot_pct", "rmse_n", "rmse_contact_n", "fit_time_s"]);

export function compareView(root: HTMLElement, ctx: Ctx): () => void {
  const canRun = atLeast(ctx.me?.role, "caregiver");
  const msg = messageLine();
  const patientSel = h("select", { id: "compare-patient" });
  const targetIn = h("input", { id: "compare-target", type: "number", min: 3, max: 6.5,
    step: 0.1, value: "6.0", inputmode: "decimal" });
  const holdIn = h("input", { id: "compare-hold", type: "number", min: 0, max: 20, step: 0.5,
    value: "3", inputmode: "decimal" });
  const runBtn = h("button", { type: "submit", id: "btn-compare", class: "btn big primary",
    disabled: !canRun }, "Compare CIC, AVIC and FAVIC");
  const form = h("form", { class: "card", id: "compare-form", "aria-labelledby": "compare-title" },
    h("h1", { id: "compare-title" }, "Compare the strategies"),
    h("p", {}, "The same virtual patient fitted three times — constant impedance (CIC), " +
      "adaptive (AVIC) and fuzzy adaptive (FAVIC) — each joint's force overlaid, with the " +
      "numbers below (the paper's Fig. 7 and 8). It runs on the side: the shield is not moved."),
    h("div", { class: "grid-form" },
      field("Virtual patient", patientSel),
      field("Target force, N", targetIn, "3–6.5 N"),
      field("Hold after the fit, s", holdIn, "0–20 s")),
    h("div", { class: "row" }, runBtn),
    canRun ? null : h("p", { class: "hint" }, "A caregiver or above runs a comparison."),
    msg.el);
  const results = h("div", { id: "compare-results", hidden: true });
  root.append(form, results);

  scenarios().then((d) => {
    fill(patientSel, d.patients.map((p) => h("option", { value: p.id },
      `${p.label} — BMI ${p.bmi.toFixed(1)}`)));
    const t = ctx.feed.state?.training;
    patientSel.value = t && d.patients.some((p) => p.id === t.patient) ? t.patient : "person2";
  }, (e: ApiError) => msg.error(e.message));

  let plots: uPlot[] = [];
  const ro = new ResizeObserver(() => {
    for (const p of plots) {
      const w = Math.max(260, (p.root.parentElement?.clientWidth ?? 420) - 4);
      if (Math.abs(w - p.width) >= 2) p.setSize({ width: w, height: CHART_H });
    }
  });

  function clear(): void {
    for (const p of plots) p.destroy();
    plots = [];
    ro.disconnect();
  }

  function draw(r: CompareResult): void {
    clear();
    const runs = STRATEGIES.map((s) => r.runs.find((x) => x.strategy === s))
      .filter((x) => x !== undefined);
    for (const x of r.runs) if (!runs.includes(x)) runs.push(x);
    const names = runs.map((x) => x.strategy);
    const charts = h("div", { class: "charts compare-charts", id: "compare-charts" });
    const summary = h("table", { class: "table", id: "compare-summary" },
      h("caption", {}, `Each strategy on ${r.patient.id} (BMI ${num(r.patient.bmi, 1)}), ` +
        `target ${num(r.target_n, 1)} N`),
      h("thead", {}, h("tr", {}, ["Strategy", "Outcome", "All four fitted at", "Highest sensor"]
        .map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, runs.map((x) => h("tr", { "data-strategy": x.strategy },
        h("th", { scope: "row" }, swatch(x.strategy)),
        h("td", {}, x.outcome),
        h("td", {}, x.t_fitted_s === null ? "—" : `${num(x.t_fitted_s, 2)} s`),
        h("td", {}, x.max_sensor_n === null ? "—" : `${num(x.max_sensor_n, 2)} N`)))));
    const rows: HTMLElement[] = [];
    for (let j = 1; j <= 4; j++) {
      runs.forEach((x, i) => {
        const m = x.joints.find((q) => q.joint === j);
        rows.push(h("tr", { "data-joint": j, "data-strategy": x.strategy,
          class: i === 0 ? "group-start" : null },
          i === 0 ? h("th", { scope: "rowgroup", rowspan: runs.length }, `Joint ${j}`) : null,
          h("th", { scope: "row" }, swatch(x.strategy)),
          COMPARE_METRICS.map(([k, , digits]) => {
            const v = m?.[k];
            const top = LOWER_BETTER.has(k) && best(runs, j, k) === x.strategy;
            return h("td", { class: top ? "best" : null },
              num(typeof v === "number" ? v : null, digits), top ? h("span", { class: "sr-only" },
                " (best)") : null);
          })));
      });
    }
    const table = h("table", { class: "table metric-table", id: "compare-table" },
      h("caption", {}, "Each joint and strategy (bold: the best of the three). “—”: not " +
        "reached, e.g. CIC's force never settled in the steady band."),
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Joint"),
        h("th", { scope: "col" }, "Strategy"),
        COMPARE_METRICS.map(([, label]) => h("th", { scope: "col" }, label)))),
      h("tbody", {}, rows));
    fill(results,
      h("section", { class: "card", "aria-labelledby": "compare-curves" },
        h("h2", { id: "compare-curves" }, `Force of each joint — ${names.map((n) =>
          n.toUpperCase()).join(", ")} on ${r.patient.id}`),
        h("p", { class: "legend-line" }, names.map((n) => swatch(n)),
          h("span", { class: "swatch target" }, "target")),
        charts),
      h("section", { class: "card", "aria-labelledby": "compare-numbers" },
        h("h2", { id: "compare-numbers" }, "The numbers"), summary, table));
    results.hidden = false;
    for (let j = 1; j <= 4; j++) {
      const plotEl = h("div", { class: "plot", role: "img", "aria-label": `Joint ${j}: the ` +
        `force of ${names.map((n) => n.toUpperCase()).join(", ")} and the target over time` });
      charts.append(h("div", { class: "card chart", id: `compare-chart-${j}`,
        "data-strategies": names.join(",") }, plotEl));
      const w = Math.max(260, (charts.clientWidth || 800) / 2 - 30);
      plots.push(new uPlot(compareChartOptions(j, names, STRATEGY_COLOURS, w, CHART_H),
        overlay(runs, j, r.target_n) as uPlot.AlignedData, plotEl));
    }
    ro.observe(charts);
  }

  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    const target = Math.min(Math.max(Number(targetIn.value) || 6, 3), 6.5);
    const hold = Math.min(Math.max(Number(holdIn.value) || 0, 0), 20);
    targetIn.value = target.toFixed(1);
    runBtn.disabled = true;
    msg.ok(`Running CIC, AVIC and FAVIC on ${patientSel.value} (a few seconds)…`);
    post<CompareResult>("/training/compare", { patient: patientSel.value || "person2",
      target_n: target, hold_s: hold }, { timeoutMs: 120_000 })
      .then((r) => { msg.clear(); draw(r); })
      .catch((e: ApiError) => msg.error(e.message))
      .finally(() => { runBtn.disabled = !canRun; });
  });

  return clear;
}

function swatch(strategy: string): HTMLElement {
  return h("span", { class: "swatch", style: `--c: ${STRATEGY_COLOURS[strategy] ?? "#333"}` },
    strategy.toUpperCase());
}
