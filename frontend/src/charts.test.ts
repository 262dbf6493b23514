import { describe, expect, it } from "vitest";
import { compareChartOptions, dayPadded, FORCE_RANGE_N, forceChartOptions } from "./charts";

describe("forceChartOptions", () => {
  it("fixes the force axis, draws force and a dashed target, no cursor", () => {
    const o = forceChartOptions(3, 400, 170);
    expect(o.width).toBe(400);
    expect(o.height).toBe(170);
    expect(o.scales?.y?.range).toEqual(FORCE_RANGE_N);
    expect(o.scales?.y?.auto).toBe(false);
    expect(o.series).toHaveLength(3);
    expect(o.series[1].label).toBe("joint 3 force");
    expect(o.series[2].dash).toEqual([8, 6]);
    expect(o.cursor?.show).toBe(false);
    expect(o.axes?.[1].label).toBe("joint 3 force, N");
  });
});

describe("dayPadded", () => {
  it("pads a single point by a day each side and a span by 5 % (at least a day)", () => {
    expect(dayPadded(null, 1000, 1000)).toEqual([1000 - 86400, 1000 + 86400]);
    const span = 100 * 86400;
    expect(dayPadded(null, 0, span)).toEqual([-0.05 * span, 1.05 * span]);
  });
});

describe("compareChartOptions", () => {
  it("draws one series per strategy in its colour, the dashed target, the legend", () => {
    const o = compareChartOptions(2, ["cic", "avic", "favic"], { cic: "#a", avic: "#b" }, 420, 230);
    expect(o.series.map((s) => s.label)).toEqual([undefined, "CIC", "AVIC", "FAVIC", "target"]);
    expect(o.series[1].stroke).toBe("#a");
    expect(o.series[3].stroke).toBe("#333333");
    expect(o.series[4].dash).toEqual([8, 6]);
    expect(o.scales?.y?.range).toEqual(FORCE_RANGE_N);
    expect(o.legend?.show).toBe(true);
    expect(o.title).toBe("Joint 2");
  });
});
