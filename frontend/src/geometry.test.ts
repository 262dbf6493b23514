import { describe, expect, it } from "vitest";
import { keelGeometry, svgPoints } from "./geometry";

describe("keelGeometry", () => {
  it("is a straight vertical keel at zero angles", () => {
    const g = keelGeometry([0, 0, 0, 0], 100, [50, 500], 10);
    expect(g.points.map((p) => p.map((v) => Math.round(v)))).toEqual([
      [50, 500], [50, 400], [50, 300], [50, 200], [50, 100],
    ]);
    expect(g.sensors).toHaveLength(7);
    for (const [x] of g.sensors) expect(x).toBeCloseTo(60); // on the patient's side (+x)
  });
  it("adds the angles up the keel and bends toward the patient", () => {
    const g = keelGeometry([20, 15, 15, 10], 100, [0, 0], 0);
    expect(g.bendDeg).toEqual([20, 35, 50, 60]);
    const tip = g.points[4];
    expect(tip[0]).toBeGreaterThan(0);
    const expectX = [20, 35, 50, 60].reduce((s, d) => s + 100 * Math.sin((d * Math.PI) / 180), 0);
    expect(tip[0]).toBeCloseTo(expectX);
  });
  it("draws a missing angle straight", () => {
    const g = keelGeometry([null, NaN, 5, 0], 10, [0, 0], 0);
    expect(g.bendDeg).toEqual([0, 0, 5, 5]);
  });
  it("formats SVG points", () => {
    expect(svgPoints([[1, 2], [3.14159, 4]])).toBe("1.0,2.0 3.1,4.0");
  });
});
