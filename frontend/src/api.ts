// The service's REST API (/api/v1): JSON in and out, the CSRF token on every unsafe request,
// errors as ApiError with the problem's `detail` in plain words (application/problem+json).

import { reportLost, reportOk } from "./conn";
import type { Scenarios, TrainingInfo } from "./training";

export const API = "/api/v1";

export class ApiError extends Error {
  readonly status: number;
  readonly body: Record<string, unknown> | null;
  constructor(status: number, message: string, body: Record<string, unknown> | null) {
    super(message);
    this.status = status;
    this.body = body;
  }
}

let csrf: string | null = null;
let onSignedOut: (() => void) | null = null;

export function setCsrf(token: string | null): void {
  csrf = token;
}

/** Called when the session is gone (a 401 on an API call): the app shows the login page. */
export function whenSignedOut(fn: () => void): void {
  onSignedOut = fn;
}

export interface RequestOptions {
  /** extra headers, e.g. Idempotency-Key */
  headers?: Record<string, string>;
  /** a 401 does not sign the page out (the login and setup forms) */
  quiet401?: boolean;
  /** abort after this many ms (default 10 s) */
  timeoutMs?: number;
}

/** One API call. Resolves to the parsed JSON (null for 204); rejects with ApiError. */
export async function call<T = unknown>(
  method: string,
  path: string,
  body?: unknown,
  opts: RequestOptions = {},
): Promise<T> {
  const headers: Record<string, string> = { Accept: "application/json", ...opts.headers };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (method !== "GET" && csrf) headers["X-CSRF-Token"] = csrf;
  const ctl = new AbortController();
  const timer = setTimeout(() => ctl.abort(), opts.timeoutMs ?? 10000);
  let res: Response;
  try {
    res = await fetch(API + path, {
      method,
      headers,
      body: body === undefined ? undefined : JSON.stringify(body),
      credentials: "same-origin",
      signal: ctl.signal,
    });
  } catch {
    reportLost("http", "the service does not answer");
    throw new ApiError(0, "The service does not answer: check the network, it retries.", null);
  } finally {
    clearTimeout(timer);
  }
  reportOk("http");
  if (res.status === 204) return null as T;
  const type = res.headers.get("content-type") ?? "";
  const parsed: unknown = type.includes("json") ? await res.json().catch(() => null) : null;
  if (!res.ok) {
    const problem = (parsed && typeof parsed === "object" ? parsed : null) as
      | Record<string, unknown>
      | null;
    const detail = problemText(res.status, problem);
    if (res.status === 401 && !opts.quiet401 && onSignedOut) onSignedOut();
    if (res.status >= 502 && res.status !== 503) reportLost("http", `the service answers ${res.status}`);
    throw new ApiError(res.status, detail, problem);
  }
  return parsed as T;
}

/** A problem's words: its detail (and the fields of a validation error). */
export function problemText(status: number, problem: Record<string, unknown> | null): string {
  const detail = typeof problem?.detail === "string" ? problem.detail : null;
  if (detail) return detail;
  const title = typeof problem?.title === "string" ? problem.title : null;
  return title ?? `the service answered ${status}`;
}

export const get = <T>(path: string, opts?: RequestOptions) => call<T>("GET", path, undefined, opts);
export const post = <T>(path: string, body?: unknown, opts?: RequestOptions) =>
  call<T>("POST", path, body, opts);
export const put = <T>(path: string, body?: unknown) => call<T>("PUT", path, body);
export const patch = <T>(path: string, body?: unknown) => call<T>("PATCH", path, body);
export const del = <T>(path: string) => call<T>("DELETE", path);

// -- the shapes the pages use ----------------------------------------------------------------

export interface Me {
  kind: string;
  id: number;
  name: string;
  role: string;
  actor: string;
  csrf_token: string | null;
}

export interface ShieldState {
  state: string;
  step: string;
  available: string[];
  joint: number;
  joint_phase: string[];
  strategy: string;
  target_n: number;
  patient: string | null;
  hatch_open: boolean;
  fault: { code: string; message: string; joint: number | null } | null;
  board_connected: boolean;
  board_needs_ack: boolean;
  supply_kpa: number | null;
  /** the training run on the simulator; null (or absent) in clinical use */
  training?: TrainingInfo | null;
}

export interface Patient {
  identifier: string;
  name: string;
  bed: string | null;
  height_cm: number | null;
  weight_kg: number | null;
  bmi?: number | null;
  notes: string | null;
  target_n: number | null;
}

/** A random Idempotency-Key, so that a retried command is carried out once. */
export function idemKey(prefix: string): string {
  const r = Math.random().toString(36).slice(2, 12);
  return `ui-${prefix}-${Date.now().toString(36)}-${r}`;
}

let scenariosCache: Promise<Scenarios> | null = null;
/** The training scenarios and virtual patients (fixed for a service's life: asked once). */
export function trainingScenarios(): Promise<Scenarios> {
  if (!scenariosCache) {
    scenariosCache = get<Scenarios>("/training/scenarios");
    scenariosCache.catch(() => { scenariosCache = null; });
  }
  return scenariosCache;
}
