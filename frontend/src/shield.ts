// The shield drawn in SVG, seen from the side: the lift, four keels bending by their measured
// angles, the seven sensors coloured by force band. Built once; `update` moves it.

import { svg } from "./dom";
import {
  BAND_COLOURS, BAND_WORDS, forceBand, JOINT_SENSORS, num, SENSOR_NAMES,
} from "./format";
import { keelGeometry, svgPoints } from "./geometry";

const W = 340;
const H = 470;
const SEG = 88;
const ORIGIN_UP: [number, number] = [120, 420];
const DROP_STOWED = 40; // how far the keel sits lower when stowed in the bed

export class ShieldView {
  readonly el: SVGSVGElement;
  private readonly keel: SVGPolylineElement;
  private readonly joints: SVGCircleElement[] = [];
  private readonly sensors: SVGCircleElement[] = [];
  private readonly sensorTitles: SVGTitleElement[] = [];
  private readonly labels: SVGTextElement[] = [];
  private readonly lift: SVGRectElement;
  private readonly desc: SVGDescElement;
  private lastKey = "";

  constructor() {
    this.desc = svg("desc", {}, "");
    this.el = svg("svg", {
      viewBox: `0 0 ${W} ${H}`, role: "img", class: "shield-svg",
      "aria-labelledby": "shield-title shield-desc",
    });
    this.desc.id = "shield-desc";
    const title = svg("title", { id: "shield-title" }, "The shield, seen from the side");
    // the bed and the patient's body (to the right)
    const bed = svg("rect", { x: 10, y: 440, width: W - 20, height: 14, rx: 4, fill: "#d9dee4" });
    const body = svg("path", {
      d: "M 300 30 C 215 90, 205 230, 222 320 C 232 380, 250 420, 262 440",
      fill: "none", stroke: "#e8c9a8", "stroke-width": 36, "stroke-linecap": "round",
      opacity: "0.7",
    });
    const bodyLabel = svg("text", { x: 250, y: 24, class: "svg-note" }, "patient");
    this.lift = svg("rect", { x: 96, y: 420, width: 48, height: 30, rx: 5, fill: "#8a96a3" });
    this.keel = svg("polyline", {
      fill: "none", stroke: "#33414f", "stroke-width": 14, "stroke-linejoin": "round",
      "stroke-linecap": "round",
    });
    this.el.append(title, this.desc, body, bodyLabel, bed, this.lift, this.keel);
    for (let j = 0; j < 4; j++) {
      const c = svg("circle", { r: 7, fill: "#fff", stroke: "#33414f", "stroke-width": 3 });
      this.joints.push(c);
      const t = svg("text", { class: "svg-label" }, `J${j + 1}`);
      this.labels.push(t);
      this.el.append(c, t);
    }
    for (let i = 0; i < 7; i++) {
      const tt = svg("title", {}, SENSOR_NAMES[i]);
      const c = svg("circle", { r: 9, stroke: "#1b1b1b", "stroke-width": 1.5 }, tt);
      c.setAttribute("data-sensor", SENSOR_NAMES[i]);
      this.sensors.push(c);
      this.sensorTitles.push(tt);
      this.el.append(c);
    }
    this.update([0, 0, 0, 0], [null, null, null, null, null, null, null], "stowed");
  }

  /** Draw the keel for these angles (deg) and forces (N; null: no reading). */
  update(angles: readonly (number | null)[], forces: readonly (number | null)[], state: string): void {
    const key = `${angles.map((a) => num(a, 1)).join()}|${forces.map((f) => num(f, 1)).join()}|${state}`;
    if (key === this.lastKey) return; // nothing visible changed
    this.lastKey = key;
    const drop = state === "stowed" ? DROP_STOWED
      : state === "raising" || state === "lowering" ? DROP_STOWED / 2 : 0;
    const origin: [number, number] = [ORIGIN_UP[0], ORIGIN_UP[1] + drop];
    const g = keelGeometry(angles, SEG, origin, 14);
    this.keel.setAttribute("points", svgPoints(g.points));
    this.lift.setAttribute("y", String(origin[1]));
    for (let j = 0; j < 4; j++) {
      const [x, y] = g.points[j];
      this.joints[j].setAttribute("cx", x.toFixed(1));
      this.joints[j].setAttribute("cy", y.toFixed(1));
      this.labels[j].setAttribute("x", (x - 36).toFixed(1));
      this.labels[j].setAttribute("y", (y - 20).toFixed(1));
    }
    const words: string[] = [];
    for (let i = 0; i < 7; i++) {
      const band = forceBand(forces[i]);
      const [x, y] = g.sensors[i];
      const c = this.sensors[i];
      c.setAttribute("cx", x.toFixed(1));
      c.setAttribute("cy", y.toFixed(1));
      c.setAttribute("fill", BAND_COLOURS[band]);
      c.setAttribute("data-band", band);
      const text = `${SENSOR_NAMES[i]}: ${num(forces[i], 1)} N, ${BAND_WORDS[band]}`;
      this.sensorTitles[i].textContent = text;
      words.push(text);
    }
    const bends = JOINT_SENSORS.map((_, j) => `joint ${j + 1} bent ${num(angles[j], 1)}°`);
    this.desc.textContent = `${bends.join(", ")}. ${words.join("; ")}.`;
  }
}

/** The colour legend of the force bands. */
export function bandLegend(): SVGSVGElement {
  const bands = ["none", "low", "ok", "high", "over", "invalid"] as const;
  const root = svg("svg", { viewBox: `0 0 ${W} 168`, class: "legend-svg", role: "img",
    "aria-label": "Sensor colours: " + bands.map((b) => BAND_WORDS[b]).join(", ") });
  bands.forEach((b, i) => {
    const x = 40;
    const y = 16 + i * 27;
    root.append(
      svg("circle", { cx: x + 8, cy: y, r: 8, fill: BAND_COLOURS[b], stroke: "#1b1b1b" }),
      svg("text", { x: x + 22, y: y + 5, class: "svg-legend" }, BAND_WORDS[b]),
    );
  });
  return root;
}
