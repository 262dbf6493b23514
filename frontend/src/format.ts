// Pure helpers: the shield's sensor layout, force bands, states and faults in a caregiver's
// words, roles. No DOM, no I/O: tested in format.test.ts.

/** The seven sensors, in the order of a sample's `f` (device/frames.py SENSOR_NAMES). */
export const SENSOR_NAMES = ["P1,1", "P1,2", "P2,1", "P2,2", "P3,1", "P3,2", "P4"] as const;
/** Sensor indices whose minimum is each joint's force feedback (P4 alone for joint 4). */
export const JOINT_SENSORS: readonly (readonly number[])[] = [[0, 1], [2, 3], [4, 5], [6]];
/** Each joint's bending range, degrees (bottom joint 1 to top joint 4). */
export const JOINT_RANGE_DEG = [20, 15, 15, 10] as const;
/** The comfortable contact band, N (DESIGN.md §1). */
export const BAND_MIN_N = 3;
export const BAND_MAX_N = 8;
/** Below this a sensor is not touching (the sequencer's contact threshold). */
export const CONTACT_N = 0.15;
/** Above this the force is close to the supervisor's trip (7.5 N). */
export const HIGH_N = 7;

/** Each joint's force: the minimum of its sensor pair; NaN if either sensor has no reading. */
export function jointForces(f: readonly (number | null)[]): number[] {
  return JOINT_SENSORS.map((idx) => {
    let m = Infinity;
    for (const i of idx) {
      const v = f[i];
      if (v === null || v === undefined || !Number.isFinite(v)) return NaN;
      if (v < m) m = v;
    }
    return m;
  });
}

export type Band = "invalid" | "none" | "low" | "ok" | "high" | "over";

/** Which colour band a sensor's force is in. `null`/NaN: the sensor gives no valid reading. */
export function forceBand(n: number | null | undefined): Band {
  if (n === null || n === undefined || !Number.isFinite(n)) return "invalid";
  if (n < CONTACT_N) return "none";
  if (n < BAND_MIN_N) return "low";
  if (n <= HIGH_N) return "ok";
  if (n <= BAND_MAX_N) return "high";
  return "over";
}

export const BAND_WORDS: Record<Band, string> = {
  invalid: "no reading",
  none: "no contact",
  low: "light touch (below 3 N)",
  ok: "comfortable (3–7 N)",
  high: "firm (7–8 N)",
  over: "too firm (above 8 N)",
};

export const BAND_COLOURS: Record<Band, string> = {
  invalid: "#444444",
  none: "#b8c0c8",
  low: "#3b82c4",
  ok: "#2e9b4e",
  high: "#e0a100",
  over: "#d62828",
};

const STATE_WORDS: Record<string, string> = {
  stowed: "Stowed",
  raising: "Rising",
  raised: "Raised",
  fitting: "Fitting",
  fitted: "Fitted",
  retracting: "Releasing",
  lowering: "Lowering",
  fault: "Fault",
  estop: "Emergency stop",
};

/** A state's name as a caregiver reads it. */
export function stateWords(state: string): string {
  return STATE_WORDS[state] ?? state;
}

const PHASE_WORDS: Record<string, string> = {
  idle: "waiting",
  approach: "moving toward the body",
  search: "feeling for the body",
  regulate: "pressing to the target",
  locked: "fitted",
  trim: "fitted, re-trimming",
  retract: "releasing",
  stowed: "straight",
};

/** One joint's phase (the sequencer's JointPhase) in words. */
export function phaseWords(phase: string): string {
  return PHASE_WORDS[phase] ?? phase;
}

/** Whether a joint's phase means it holds the target force. */
export function jointFitted(phase: string): boolean {
  return phase === "locked" || phase === "trim";
}

export interface Fault {
  code: string;
  message: string;
  joint: number | null;
}

const FAULT_NEXT_STEP: Record<string, string> = {
  estop:
    "The emergency stop was pressed: every keel let go of its force. Make sure the patient " +
    "is safe and comfortable.",
  FORCE_CEILING:
    "A contact force went above the safe ceiling and the shield let go at once. Check how " +
    "the patient lies before fitting again, perhaps with a lower target force.",
  FORCE_RATE:
    "A force rose faster than is safe (the patient may have moved). Check how the patient lies.",
  NO_CONTACT:
    "A keel found no body where it expected one: the patient may not be in position. Check " +
    "the patient's position (and their height and weight on record).",
  SUPPLY_PRESSURE:
    "The air supply pressure is outside its safe range. Check the pump and its hoses.",
  STALE_DATA: "The control box stopped sending readings. Check its cable.",
  SENSOR_INVALID: "A force sensor gives no valid reading. Check the sensor's cable.",
  SENSOR_STUCK: "A force sensor looks stuck. Check the sensor before fitting again.",
  APPROACH_SPEED: "A keel moved faster than is safe. Call the technician if it happens again.",
  LOOP_OVERRUN: "The control computer fell behind. Call the technician if it happens again.",
  BOARD_DEADMAN: "The control box lost contact with the control computer and let go by itself.",
  BOARD_ESTOP: "The bed's own emergency stop button was pressed. Release it first.",
  BOARD_CEILING: "The control box saw a force above its own ceiling and let go by itself.",
  BOARD_FAULT: "The control box reports a fault of its own. Check it, then reset.",
};

/** What to do about a latched fault, in words, for the role reading it. */
export function faultAdvice(fault: Fault, role: string): string {
  const todo =
    FAULT_NEXT_STEP[fault.code] ??
    "The shield released its force by itself. Make sure the patient is safe and comfortable, " +
      "and remove the cause.";
  const reset = atLeast(role, "supervisor")
    ? "Then press Reset: the shield releases every keel and lowers into the bed."
    : "Then call a supervisor to reset: the shield releases every keel and lowers into the bed.";
  return `${todo} ${reset}`;
}

export const ROLES = ["viewer", "caregiver", "supervisor", "admin"] as const;
export type Role = (typeof ROLES)[number];

/** Whether `role` is at least `min` (viewer < caregiver < supervisor < admin). */
export function atLeast(role: string | null | undefined, min: Role): boolean {
  const have = ROLES.indexOf((role ?? "") as Role);
  return have >= 0 && have >= ROLES.indexOf(min);
}

/** A number for display: `digits` decimals, "—" when missing. */
export function num(x: number | null | undefined, digits = 1): string {
  return x === null || x === undefined || !Number.isFinite(x) ? "—" : x.toFixed(digits);
}

/** An ISO time as local date and time, "—" when missing. */
export function when(iso: string | null | undefined): string {
  if (!iso) return "—";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  return d.toLocaleString(undefined, {
    year: "numeric", month: "2-digit", day: "2-digit", hour: "2-digit", minute: "2-digit",
  });
}

/** The target force range the UI offers (the server's own check has the last word). */
export const TARGET_MIN_N = 3;
export const TARGET_MAX_N = 8;

/** Clamp a target force into 3–8 N, NaN → the default 6 N. */
export function clampTarget(x: number): number {
  if (!Number.isFinite(x)) return 6;
  return Math.min(Math.max(x, TARGET_MIN_N), TARGET_MAX_N);
}
