import { describe, expect, it } from "vitest";
import { SampleRing } from "./ring";

describe("SampleRing", () => {
  it("keeps the newest rows in order, as contiguous views", () => {
    const r = new SampleRing(4, 2);
    expect(r.length).toBe(0);
    expect(Number.isNaN(r.last(0))).toBe(true);
    for (let i = 0; i < 10; i++) r.push([i, 10 * i]);
    expect(r.length).toBe(4);
    expect(r.total).toBe(10);
    const [t, y] = r.view();
    expect(Array.from(t)).toEqual([6, 7, 8, 9]);
    expect(Array.from(y)).toEqual([60, 70, 80, 90]);
    expect(r.last(1)).toBe(90);
  });
  it("stores missing values as NaN and works before it wraps", () => {
    const r = new SampleRing(8, 2);
    r.push([0, null]);
    r.push([1, 2]);
    const [t, y] = r.view();
    expect(Array.from(t)).toEqual([0, 1]);
    expect(Number.isNaN(y[0])).toBe(true);
    r.clear();
    expect(r.length).toBe(0);
  });
  it("every wrap position gives the last rows", () => {
    const r = new SampleRing(5, 1);
    for (let i = 0; i < 23; i++) {
      r.push([i]);
      const want = [];
      for (let k = Math.max(0, i - 4); k <= i; k++) want.push(k);
      expect(Array.from(r.view()[0])).toEqual(want);
    }
  });
});
