// Pure geometry of the shield drawing: four keel segments in series, bottom (joint 1) to top
// (joint 4), each bending by its measured angle toward the patient (to the right, +x), in SVG
// coordinates (y grows downward). Tested in geometry.test.ts.

import { JOINT_SENSORS } from "./format";

export type Pt = readonly [number, number];

export interface KeelGeometry {
  /** The five joint points: joint 1's axis … the tip of segment 4. */
  points: Pt[];
  /** The seven sensors' positions, on the patient's side of their segment. */
  sensors: Pt[];
  /** Each segment's cumulative bend, degrees from vertical. */
  bendDeg: number[];
}

/** Where each sensor sits along its segment (fraction of the length) — pairs side by side. */
const SENSOR_AT = [0.42, 0.72];

/**
 * The keel's shape for four joint angles (degrees; NaN counts as 0 — straight), segments of
 * `length`, joint 1 at `origin`, the sensors `offset` to the patient's side of the keel.
 */
export function keelGeometry(
  anglesDeg: readonly (number | null)[],
  length: number,
  origin: Pt,
  offset: number,
): KeelGeometry {
  const points: Pt[] = [origin];
  const bendDeg: number[] = [];
  const sensors: Pt[] = [];
  let theta = 0;
  for (let j = 0; j < 4; j++) {
    const a = anglesDeg[j];
    theta += a === null || a === undefined || !Number.isFinite(a) ? 0 : a;
    bendDeg.push(theta);
    const r = (theta * Math.PI) / 180;
    const dir: Pt = [Math.sin(r), -Math.cos(r)];
    const normal: Pt = [Math.cos(r), Math.sin(r)];
    const [x, y] = points[j];
    points.push([x + length * dir[0], y + length * dir[1]]);
    const idx = JOINT_SENSORS[j];
    idx.forEach((_, k) => {
      const at = idx.length === 1 ? 0.6 : SENSOR_AT[k];
      sensors.push([
        x + at * length * dir[0] + offset * normal[0],
        y + at * length * dir[1] + offset * normal[1],
      ]);
    });
  }
  return { points, sensors, bendDeg };
}

/** Points as an SVG `points` attribute, rounded to 0.1. */
export function svgPoints(points: readonly Pt[]): string {
  return points.map(([x, y]) => `${x.toFixed(1)},${y.toFixed(1)}`).join(" ");
}
