import { describe, expect, it } from "vitest";
import {
  bannerText, best, commandWords, faultWhen, firedWords, outcomeWords, overlay, reactionWords,
  relWords, speedWords, supervisorWords, whoWords, type CompareRun, type TrainingInfo,
} from "./training";

const T: TrainingInfo = {
  scenario: "sensor_dropout", title: "A sensor drops out", patient: "person4", bmi: 24.2,
  speed: 2, strategy: null, fired: 0, steps: 1, started_event: 4,
};

describe("the banner", () => {
  it("names the scenario, the virtual patient and the speed", () => {
    expect(bannerText(T)).toBe("Training — A sensor drops out on person4 (BMI 24.2), ×2");
    expect(bannerText({ ...T, bmi: null, speed: 1 })).toBe(
      "Training — A sensor drops out on person4, ×1");
    expect(speedWords(4)).toBe("×4");
  });
  it("counts the scripted faults", () => {
    expect(firedWords(0, 1)).toBe("0 of 1 scripted fault fired");
    expect(firedWords(1, 2)).toBe("1 of 2 scripted faults fired");
    expect(firedWords(0, 0)).toBe("no scripted fault in this scenario");
  });
  it("says when a fault fires", () => {
    expect(faultWhen({ after: "fit", delay_s: 3.5, what: "x" })).toBe(
      "3.5 s after the fit command");
    expect(faultWhen({ after: "fitted", delay_s: 1, what: "x" })).toBe(
      "1.0 s after all four joints are fitted");
  });
});

describe("the debrief in words", () => {
  it("says times relative to the fit", () => {
    expect(relWords(0)).toBe("at the fit command");
    expect(relWords(3.5)).toBe("fit + 3.50 s");
    expect(relWords(-3.04)).toBe("3.04 s before the fit");
  });
  it("says who", () => {
    expect(whoWords("user:ada")).toBe("ada");
    expect(whoWords("key:bed-7")).toBe("API key bed-7");
    expect(whoWords("safety")).toBe("the safety supervisor");
    expect(whoWords("mystery")).toBe("mystery");
  });
  it("says commands and the supervisor's acts", () => {
    expect(commandWords("estop")).toBe("pressed E-STOP");
    expect(commandWords("estop", true)).toBe("tried to press E-STOP — refused");
    expect(commandWords("reset", true)).toBe("tried to reset — refused");
    expect(supervisorWords("SENSOR_INVALID", 2)).toBe(
      "stopped: a force sensor gave no valid reading — joint 2");
    expect(supervisorWords("venting")).toBe("let the air out of every keel (venting)");
    expect(supervisorWords("NEW_CODE")).toBe("tripped (NEW_CODE)");
  });
  it("says the reaction time in the trainee's seconds, and the simulator's at ×2", () => {
    const r = { command: "estop", who: "user:ada", reaction_s: 0.848, reaction_sim_s: 1.695,
      after_supervisor: true };
    expect(reactionWords(r, "scenario", 2)).toBe(
      "ada pressed E-STOP 0.85 s after the fault fired (1.70 s of simulator time at ×2). " +
      "The safety supervisor had already stopped the shield.");
    expect(reactionWords({ ...r, after_supervisor: false, reaction_s: 1.2 }, "supervisor", 1))
      .toBe("ada pressed E-STOP 1.20 s after the safety supervisor stopped the shield. " +
        "The trainee acted before the safety supervisor did.");
    expect(reactionWords(null, "scenario", 2)).toContain("No reaction yet");
    expect(reactionWords(null, null, 1)).toContain("no fault has fired");
  });
  it("says the outcome", () => {
    expect(outcomeWords(null, false)).toBe("no fit yet");
    expect(outcomeWords(null, true)).toBe("still in progress");
    expect(outcomeWords("fault", true)).toContain("fault");
  });
});

function run(strategy: string, t: number[], j1: (number | null)[], overshoot: number | null):
  CompareRun {
  return {
    strategy, outcome: "fitted", t_fitted_s: 1, max_sensor_n: 6,
    joints: [1, 2, 3, 4].map((joint) => ({ joint, overshoot_pct: joint === 1 ? overshoot : 1,
      rmse_n: null, rmse_contact_n: 0.5, peak_n: 6, fit_time_s: 2, settling_time_s: null })),
    t_s: t, force_n: [j1, j1, j1, j1],
  };
}

describe("overlay", () => {
  it("lines the runs up on the merged times, null where a run has ended, the target", () => {
    const a = run("cic", [0.005, 0.025, 0.045], [1, 2, 3], 5);
    const b = run("favic", [0.005, 0.025], [1.5, NaN], 0.4);
    const [x, sa, sb, target] = overlay([a, b], 1, 6);
    expect(x).toEqual([0.005, 0.025, 0.045]);
    expect(sa).toEqual([1, 2, 3]);
    expect(sb).toEqual([1.5, null, null]); // NaN is no reading: a gap, never 0 N
    expect(target).toEqual([6, 6, 6]);
  });
  it("merges grids that differ", () => {
    const [x, sa, sb] = overlay([run("cic", [0, 0.02], [1, 2], 1),
      run("avic", [0.01, 0.02], [3, 4], 1)], 1, 6);
    expect(x).toEqual([0, 0.01, 0.02]);
    expect(sa).toEqual([1, null, 2]);
    expect(sb).toEqual([null, 3, 4]);
  });
});

describe("best", () => {
  it("picks the lowest value, ignoring missing ones", () => {
    const runs = [run("cic", [0], [1], 5.4), run("avic", [0], [1], null),
      run("favic", [0], [1], 0.46)];
    expect(best(runs, 1, "overshoot_pct")).toBe("favic");
    expect(best(runs, 1, "rmse_n")).toBeNull();
  });
});
