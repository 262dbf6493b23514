// Training on the simulator (issue 7), the pure part: the banner's words, the debrief in a
// trainer's words, and the strategy comparison's curves lined up for uPlot. No DOM, no I/O:
// tested in training.test.ts. The pages are pages/training.ts, debrief.ts, compare.ts.

/** `state.training`: null in clinical use (backend/service/training.py `TrainingRun.info`). */
export interface TrainingInfo {
  scenario: string;
  title: string;
  patient: string;
  bmi: number | null;
  speed: number;
  strategy: string | null;
  fired: number;
  steps: number;
  started_event: number;
}

export interface ScenarioFault { after: string; delay_s: number; what: string }
export interface Scenario { id: string; title: string; description: string; faults: ScenarioFault[] }
export interface VirtualPatient { id: string; label: string; bmi: number; sex: string; age: number }
export interface Scenarios { scenarios: Scenario[]; patients: VirtualPatient[]; speeds: number[] }

/** ×2, ×1.5 — the speed as the banner says it. */
export function speedWords(speed: number): string {
  return `×${Number.isInteger(speed) ? speed.toFixed(0) : String(speed)}`;
}

/** The banner on every page while training runs. */
export function bannerText(t: TrainingInfo): string {
  const who = t.bmi !== null && t.bmi !== undefined ? `${t.patient} (BMI ${t.bmi.toFixed(1)})`
    : t.patient;
  return `Training — ${t.title} on ${who}, ${speedWords(t.speed)}`;
}

/** "1 of 1 scripted faults fired", "no scripted fault". */
export function firedWords(fired: number, steps: number): string {
  if (!steps) return "no scripted fault in this scenario";
  return `${fired} of ${steps} scripted fault${steps === 1 ? "" : "s"} fired`;
}

/** When a scripted fault fires, as the scenario list gives it. */
export function faultWhen(f: ScenarioFault): string {
  const anchor = f.after === "fitted" ? "all four joints are fitted" : "the fit command";
  return `${f.delay_s.toFixed(1)} s after ${anchor}`;
}

/** A debrief time (loop seconds relative to the fit command) in words. */
export function relWords(t: number): string {
  if (Math.abs(t) < 0.0005) return "at the fit command";
  return t < 0 ? `${(-t).toFixed(2)} s before the fit` : `fit + ${t.toFixed(2)} s`;
}

/** Who did it: "ada", "API key bed-7", "the safety supervisor", "the scenario", … */
export function whoWords(source: string): string {
  if (source.startsWith("user:")) return source.slice(5);
  if (source.startsWith("key:")) return `API key ${source.slice(4)}`;
  return ({
    safety: "the safety supervisor", loop: "the controller", board: "the control box",
    scenario: "the scenario", supervisor: "the safety supervisor",
  } as Record<string, string>)[source] ?? source;
}

const COMMAND_WORDS: Record<string, string> = {
  raise: "raised the shield", fit: "started the fit", retract: "retracted the shield",
  estop: "pressed E-STOP", reset: "reset the shield", hatch: "moved the hip hatch",
};

/** A trainee's command in words ("pressed E-STOP"). */
export function commandWords(command: string | null | undefined, refused = false): string {
  const c = command ?? "?";
  if (refused) return `tried to ${({ estop: "press E-STOP" } as Record<string, string>)[c] ?? c}` +
    " — refused";
  return COMMAND_WORDS[c] ?? c;
}

const SUPERVISOR_WORDS: Record<string, string> = {
  FORCE_CEILING: "stopped: a contact force went above the safe ceiling",
  FORCE_RATE: "stopped: a force rose faster than is safe",
  NO_CONTACT: "stopped: a keel found no body (patient not in position)",
  SUPPLY_PRESSURE: "stopped: the air supply pressure left its safe range",
  STALE_DATA: "stopped: the control box stopped sending readings",
  SENSOR_INVALID: "stopped: a force sensor gave no valid reading",
  SENSOR_STUCK: "stopped: a force sensor looked stuck",
  APPROACH_SPEED: "stopped: a keel moved faster than is safe",
  LOOP_OVERRUN: "stopped: the control computer fell behind",
  BOARD_DEADMAN: "the control box let go by itself: it lost contact with the computer",
  BOARD_ESTOP: "saw the emergency stop on",
  BOARD_CEILING: "the control box let go by itself: a force above its own ceiling",
  BOARD_FAULT: "the control box reported a fault of its own",
  venting: "let the air out of every keel (venting)",
  fit_aborted: "stopped the fit",
};

/** What the safety supervisor (or the sequencer) did, in words. */
export function supervisorWords(code: string | null | undefined, joint?: number | null): string {
  const c = code ?? "";
  const w = SUPERVISOR_WORDS[c] ?? (c ? `tripped (${c})` : "acted");
  return joint ? `${w} — joint ${joint}` : w;
}

export interface Reaction {
  command: string;
  who: string;
  reaction_s: number;
  reaction_sim_s: number;
  after_supervisor: boolean;
}

/** The reaction time as a trainer says it. */
export function reactionWords(r: Reaction | null, from: string | null, speed: number): string {
  if (!r) {
    return from ? "No reaction yet: the trainee has not pressed E-STOP, retracted or reset since " +
      `the ${from === "scenario" ? "fault fired" : "safety supervisor stopped the shield"}.`
      : "Nothing to react to yet: no fault has fired.";
  }
  const since = from === "supervisor" ? "the safety supervisor stopped the shield" : "the fault fired";
  const sim = speed !== 1 ? ` (${r.reaction_sim_s.toFixed(2)} s of simulator time at ` +
    `${speedWords(speed)})` : "";
  const sup = r.after_supervisor ? " The safety supervisor had already stopped the shield."
    : " The trainee acted before the safety supervisor did.";
  return `${whoWords(r.who)} ${commandWords(r.command)} ${r.reaction_s.toFixed(2)} s after ` +
    `${since}${sim}.${sup}`;
}

const OUTCOME_WORDS: Record<string, string> = {
  fitted: "fitted, then retracted", retracted: "retracted before all joints were fitted",
  aborted: "the fit was aborted", fault: "ended in a fault (or an emergency stop)",
  interrupted: "interrupted by a new fit",
};

export function outcomeWords(outcome: string | null | undefined, fitStarted: boolean): string {
  if (!fitStarted) return "no fit yet";
  return outcome ? OUTCOME_WORDS[outcome] ?? outcome : "still in progress";
}

// -- the strategy comparison -----------------------------------------------------------------

export interface CompareJoint {
  joint: number;
  overshoot_pct: number | null;
  rmse_n: number | null;
  rmse_contact_n: number | null;
  peak_n: number | null;
  fit_time_s: number | null;
  settling_time_s: number | null;
  [k: string]: unknown;
}

export interface CompareRun {
  strategy: string;
  outcome: string;
  t_fitted_s: number | null;
  max_sensor_n: number | null;
  joints: CompareJoint[];
  t_s: number[];
  force_n: (number | null)[][];
}

export interface CompareResult {
  patient: { id: string; bmi: number };
  target_n: number;
  hold_s: number;
  runs: CompareRun[];
}

/** Each strategy's colour (distinct for colour-blind readers too) in the overlaid charts. */
export const STRATEGY_COLOURS: Record<string, string> = {
  cic: "#d55e00", avic: "#0072b2", favic: "#009e73",
};

/**
 * One joint's curves of every run on one x axis, for uPlot: [t, run 1, run 2, …, target].
 * The runs are sampled on the same 50 Hz grid but end at different times (a slower strategy
 * fits later): the times are merged (to the millisecond) and a run has null where it has no
 * point — a gap, never a 0 N.
 */
export function overlay(runs: CompareRun[], joint: number, target: number): (number | null)[][] {
  const key = (t: number) => Math.round(t * 1000);
  const times = new Map<number, number>();
  for (const r of runs) for (const t of r.t_s) if (!times.has(key(t))) times.set(key(t), t);
  const keys = [...times.keys()].sort((a, b) => a - b);
  const index = new Map(keys.map((k, i) => [k, i]));
  const x = keys.map((k) => times.get(k) as number);
  const series = runs.map((r) => {
    const col: (number | null)[] = new Array(x.length).fill(null);
    const f = r.force_n[joint - 1] ?? [];
    r.t_s.forEach((t, i) => {
      const v = f[i];
      col[index.get(key(t)) as number] = v === undefined || v === null || !Number.isFinite(v)
        ? null : v;
    });
    return col;
  });
  return [x, ...series, x.map(() => target)];
}

/** The metric table's columns: key, heading, decimals. */
export const COMPARE_METRICS: [keyof CompareJoint & string, string, number][] = [
  ["overshoot_pct", "overshoot, %", 2],
  ["rmse_n", "RMSE when steady, N", 3],
  ["rmse_contact_n", "RMSE from contact, N", 3],
  ["peak_n", "peak, N", 2],
  ["fit_time_s", "fit time, s", 2],
];

/** Per joint, which strategy has the lowest value of a metric (null when none has one). */
export function best(runs: CompareRun[], joint: number, metric: keyof CompareJoint): string | null {
  let who: string | null = null;
  let low = Infinity;
  for (const r of runs) {
    const v = r.joints.find((j) => j.joint === joint)?.[metric];
    if (typeof v === "number" && Number.isFinite(v) && v < low) {
      low = v;
      who = r.strategy;
    }
  }
  return who;
}
