import { describe, expect, it } from "vitest";
import {
  atLeast, clampTarget, faultAdvice, forceBand, jointFitted, jointForces, num, phaseWords,
  stateWords,
} from "./format";

describe("jointForces", () => {
  it("takes the minimum of each pair and P4 alone", () => {
    expect(jointForces([5, 6, 7, 4, 3, 3.5, 6.1])).toEqual([5, 4, 3, 6.1]);
  });
  it("is NaN, never 0, when a sensor of the pair has no reading", () => {
    const f = jointForces([null, 6, 7, 4, 3, 3.5, null]);
    expect(Number.isNaN(f[0])).toBe(true);
    expect(f[1]).toBe(4);
    expect(Number.isNaN(f[3])).toBe(true);
  });
});

describe("forceBand", () => {
  it("maps forces to bands at the documented edges", () => {
    expect(forceBand(null)).toBe("invalid");
    expect(forceBand(NaN)).toBe("invalid");
    expect(forceBand(0)).toBe("none");
    expect(forceBand(0.149)).toBe("none");
    expect(forceBand(0.15)).toBe("low");
    expect(forceBand(2.99)).toBe("low");
    expect(forceBand(3)).toBe("ok");
    expect(forceBand(7)).toBe("ok");
    expect(forceBand(7.01)).toBe("high");
    expect(forceBand(8)).toBe("high");
    expect(forceBand(8.01)).toBe("over");
  });
});

describe("words", () => {
  it("names states and phases, unknown ones as they are", () => {
    expect(stateWords("estop")).toBe("Emergency stop");
    expect(stateWords("retracting")).toBe("Releasing");
    expect(stateWords("weird")).toBe("weird");
    expect(phaseWords("locked")).toBe("fitted");
    expect(jointFitted("locked")).toBe(true);
    expect(jointFitted("trim")).toBe(true);
    expect(jointFitted("regulate")).toBe(false);
  });
  it("tells who resets a fault", () => {
    const f = { code: "estop", message: "Emergency stop pressed.", joint: null };
    expect(faultAdvice(f, "supervisor")).toContain("press Reset");
    expect(faultAdvice(f, "caregiver")).toContain("call a supervisor");
    expect(faultAdvice({ ...f, code: "SOMETHING_NEW" }, "admin")).toContain("released its force");
  });
});

describe("roles", () => {
  it("orders viewer < caregiver < supervisor < admin", () => {
    expect(atLeast("admin", "supervisor")).toBe(true);
    expect(atLeast("supervisor", "supervisor")).toBe(true);
    expect(atLeast("caregiver", "supervisor")).toBe(false);
    expect(atLeast("viewer", "viewer")).toBe(true);
    expect(atLeast(undefined, "viewer")).toBe(false);
    expect(atLeast("root", "viewer")).toBe(false);
  });
});

describe("numbers", () => {
  it("formats and clamps", () => {
    expect(num(6.04)).toBe("6.0");
    expect(num(null)).toBe("—");
    expect(num(NaN, 2)).toBe("—");
    expect(clampTarget(9)).toBe(8);
    expect(clampTarget(1)).toBe(3);
    expect(clampTarget(NaN)).toBe(6);
  });
});
