// The live feed: one WebSocket to /api/v1/live while signed in (reconnecting by itself), the
// shield's state (the socket's hello, re-read on every event and every 2 s), and a ring of
// each joint's force for the charts. Pages subscribe; nothing here touches the DOM.

import { get, type ShieldState } from "./api";
import { reportLost, reportOk } from "./conn";
import { jointForces } from "./format";
import { SampleRing } from "./ring";

export interface LiveSample {
  n: number;
  t: number;
  f: (number | null)[];
  a: (number | null)[];
  r: (number | null)[];
  target: number;
  state: string;
  joint: number;
  faults: number;
  status: number;
  session?: number | null;
}

export interface LiveEvent {
  type: "event";
  id: number;
  kind: string;
  state: string;
  message: string;
  time?: string;
  data?: Record<string, unknown>;
}

/** Ring columns: time, the four joints' forces, the target. */
export const COL_T = 0;
export const COL_TARGET = 5;
/** 15 s of samples at the full 200 Hz. */
export const RING_ROWS = 3000;

const POLL_MS = 2000;
const BACKOFF_MS = [500, 1000, 2000, 4000, 5000];

type Fn<T> = (x: T) => void;

export class LiveFeed {
  readonly ring = new SampleRing(RING_ROWS, 6);
  latest: LiveSample | null = null;
  state: ShieldState | null = null;
  events: LiveEvent[] = [];
  received = 0;
  lost = 0;
  open = false;
  private ws: WebSocket | null = null;
  private rateHz = 10;
  private batchMs = 100;
  private running = false;
  private attempt = 0;
  private retryTimer: number | undefined;
  private pollTimer: number | undefined;
  private refreshTimer: number | undefined;
  private readonly stateFns = new Set<Fn<ShieldState>>();
  private readonly eventFns = new Set<Fn<LiveEvent>>();

  start(): void {
    if (this.running) return;
    this.running = true;
    this.connect();
    this.pollTimer = window.setInterval(() => void this.refreshState(), POLL_MS);
    void this.refreshState();
  }

  stop(): void {
    this.running = false;
    window.clearInterval(this.pollTimer);
    window.clearTimeout(this.retryTimer);
    window.clearTimeout(this.refreshTimer);
    const ws = this.ws;
    this.ws = null;
    this.open = false;
    ws?.close(1000, "signed out");
    reportOk("live");
  }

  /** Ask for another sample rate (1–200 Hz) and batch period; kept across reconnects. */
  setRate(rateHz: number, batchMs = this.batchMs): void {
    this.rateHz = rateHz;
    this.batchMs = batchMs;
    if (this.ws && this.open) this.ws.send(JSON.stringify({ rate_hz: rateHz, batch_ms: batchMs }));
  }

  onState(fn: Fn<ShieldState>): () => void {
    this.stateFns.add(fn);
    if (this.state) fn(this.state);
    return () => this.stateFns.delete(fn);
  }

  onEvent(fn: Fn<LiveEvent>): () => void {
    this.eventFns.add(fn);
    return () => this.eventFns.delete(fn);
  }

  /** Re-read the state now (after a command, an event, or on the 2 s poll). */
  async refreshState(): Promise<void> {
    if (!this.running) return;
    try {
      this.setState(await get<ShieldState>("/state"));
    } catch {
      // the API reports a lost connection itself; the next poll tries again
    }
  }

  /** A state from elsewhere (a command's answer). */
  setState(s: ShieldState): void {
    this.state = s;
    for (const fn of this.stateFns) fn(s);
  }

  private soon(): void {
    window.clearTimeout(this.refreshTimer);
    this.refreshTimer = window.setTimeout(() => void this.refreshState(), 30);
  }

  private connect(): void {
    if (!this.running) return;
    const proto = location.protocol === "https:" ? "wss" : "ws";
    const url = `${proto}://${location.host}/api/v1/live?rate_hz=${this.rateHz}&batch_ms=${this.batchMs}`;
    let ws: WebSocket;
    try {
      ws = new WebSocket(url);
    } catch {
      this.retry();
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.open = true;
      this.attempt = 0;
      reportOk("live");
      // the rate a page asked for while the socket was still connecting
      ws.send(JSON.stringify({ rate_hz: this.rateHz, batch_ms: this.batchMs }));
    };
    ws.onmessage = (ev) => this.handle(ev.data);
    ws.onclose = () => {
      if (this.ws !== ws) return;
      this.open = false;
      this.ws = null;
      if (!this.running) return;
      reportLost("live", "the live connection to the shield is lost");
      this.retry();
    };
  }

  private retry(): void {
    const wait = BACKOFF_MS[Math.min(this.attempt, BACKOFF_MS.length - 1)];
    this.attempt++;
    window.clearTimeout(this.retryTimer);
    this.retryTimer = window.setTimeout(() => {
      // a 401 here sends the page to the login; else reconnect
      get("/auth/me").then(() => this.connect(), () => this.retry());
    }, wait);
  }

  private handle(text: unknown): void {
    if (typeof text !== "string") return;
    let msg: { type?: string; [k: string]: unknown };
    try {
      msg = JSON.parse(text);
    } catch {
      return;
    }
    if (msg.type === "samples") {
      const samples = msg.samples as LiveSample[];
      this.lost += typeof msg.lost === "number" ? msg.lost : 0;
      const row: number[] = [0, 0, 0, 0, 0, 0];
      for (const s of samples) {
        const jf = jointForces(s.f);
        row[0] = s.t;
        row[1] = jf[0];
        row[2] = jf[1];
        row[3] = jf[2];
        row[4] = jf[3];
        row[5] = s.target;
        this.ring.push(row);
      }
      this.received += samples.length;
      const last = samples[samples.length - 1];
      if (last) {
        this.latest = last;
        if (this.state && last.state !== this.state.state) this.soon();
      }
    } else if (msg.type === "hello") {
      if (msg.state) this.setState(msg.state as ShieldState);
    } else if (msg.type === "event") {
      const ev = msg as unknown as LiveEvent;
      this.events.push(ev);
      if (this.events.length > 50) this.events.shift();
      for (const fn of this.eventFns) fn(ev);
      this.soon();
    }
  }
}

export const feed = new LiveFeed();
