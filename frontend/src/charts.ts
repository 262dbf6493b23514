// The live force charts: one uPlot per joint, built once, fed views of the ring on animation
// frames (never rebuilt per sample). `forceChartOptions` is pure and tested.

import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";

/** The y range every force chart shows, N (the comfortable band is 3–8 N). */
export const FORCE_RANGE_N: [number, number] = [0, 9];

export function forceChartOptions(joint: number, width: number, height: number): uPlot.Options {
  return {
    title: "",
    width,
    height,
    pxAlign: 0,
    cursor: { show: false },
    legend: { show: false },
    scales: {
      x: { time: false },
      y: { auto: false, range: FORCE_RANGE_N },
    },
    axes: [
      { label: "time, s", size: 36, labelSize: 16, font: "13px system-ui, sans-serif",
        labelFont: "13px system-ui, sans-serif" },
      { label: `joint ${joint} force, N`, size: 44, labelSize: 18,
        font: "13px system-ui, sans-serif", labelFont: "13px system-ui, sans-serif",
        splits: () => [0, 3, 6, 8] },
    ],
    series: [
      {},
      { label: `joint ${joint} force`, stroke: "#1f5fa8", width: 2, points: { show: false } },
      { label: "target", stroke: "#6b6b6b", width: 1.5, dash: [8, 6], points: { show: false } },
    ],
  };
}

export interface Chart {
  plot: uPlot;
  resize(width: number): void;
  setData(t: Float64Array, force: Float64Array, target: Float64Array): void;
  destroy(): void;
}

export function forceChart(el: HTMLElement, joint: number, width: number, height: number): Chart {
  const empty = [new Float64Array(0), new Float64Array(0), new Float64Array(0)];
  const plot = new uPlot(forceChartOptions(joint, width, height), empty as uPlot.AlignedData, el);
  return {
    plot,
    resize(w: number) {
      if (Math.abs(w - plot.width) >= 2) plot.setSize({ width: w, height });
    },
    setData(t, force, target) {
      plot.setData([t, force, target] as unknown as uPlot.AlignedData);
    },
    destroy() {
      plot.destroy();
    },
  };
}

/** The x range of a date axis: at least a day either side of one point. */
export function dayPadded(_u: unknown, min: number, max: number): [number, number] {
  const pad = Math.max((max - min) * 0.05, 86400);
  return [min - pad, max + pad];
}

/** A small static line chart (a patient's trend): x values and named series. */
export function lineChart(
  el: HTMLElement,
  x: number[],
  series: { label: string; values: (number | null)[]; stroke: string; scale?: string }[],
  opts: { width: number; height: number; xLabel: string; yLabel: string; y2Label?: string },
): uPlot {
  const axes: uPlot.Axis[] = [
    { label: opts.xLabel, values: (_u, ticks) => ticks.map((v) => new Date(v * 1000)
      .toLocaleDateString()) },
    { label: opts.yLabel, scale: "y" },
  ];
  if (opts.y2Label) axes.push({ label: opts.y2Label, scale: "y2", side: 1, grid: { show: false } });
  return new uPlot(
    {
      width: opts.width,
      height: opts.height,
      scales: { x: { time: false, range: dayPadded } },
      axes,
      series: [
        {},
        ...series.map((s) => ({
          label: s.label, stroke: s.stroke, width: 2, scale: s.scale ?? "y",
          points: { show: true, size: 7 },
        })),
      ],
    },
    [x, ...series.map((s) => s.values)] as uPlot.AlignedData,
    el,
  );
}

/** The strategy comparison (the paper's Fig. 7): one joint, each strategy's force overlaid
 * (colours by strategy), the target dashed, 0–9 N, a legend naming the strategies. */
export function compareChartOptions(
  joint: number, strategies: string[], colours: Record<string, string>, width: number,
  height: number,
): uPlot.Options {
  const font = "13px system-ui, sans-serif";
  return {
    title: `Joint ${joint}`,
    width,
    height,
    cursor: { drag: { x: false, y: false } },
    legend: { show: true, live: false },
    scales: { x: { time: false }, y: { auto: false, range: FORCE_RANGE_N } },
    axes: [
      { label: "time since the fit command, s", size: 36, labelSize: 16, font, labelFont: font },
      { label: `joint ${joint} force, N`, size: 44, labelSize: 18, font, labelFont: font,
        splits: () => [0, 3, 6, 8] },
    ],
    series: [
      {},
      ...strategies.map((s) => ({
        label: s.toUpperCase(), stroke: colours[s] ?? "#333333", width: 2,
        points: { show: false }, spanGaps: false,
      })),
      { label: "target", stroke: "#6b6b6b", width: 1.5, dash: [8, 6], points: { show: false } },
    ],
  };
}
