// The Live page: the shield's state in words, the drawing, each joint's force against the
// target, Raise / Fit / Retract (enabled only when the state allows), the hip hatch, choosing
// the patient, strategy and target before a fit, the fault panel with Reset, the board link.
// In training mode (state.training) the fit is on the virtual patient: no clinical patient is
// chosen, and the fault panel offers Repair (what the scenario broke) before Reset.

import { ApiError, get, idemKey, post, put, type Patient, type ShieldState } from "../api";
import type { Page } from "../app";
import { connectionLost, onConnection } from "../conn";
import { forceChart, type Chart } from "../charts";
import { field, fill, h, messageLine } from "../dom";
import {
  atLeast, clampTarget, faultAdvice, jointFitted, num, phaseWords, stateWords,
} from "../format";
import { COL_T, COL_TARGET } from "../live";
import { firedWords } from "../training";
import { bandLegend, ShieldView } from "../shield";

/** For the browser tests: ``samples`` and ``lost`` as counted at the animation frame of time
 * ``at`` (ms, performance.now()): a rate from two of them does not depend on how late frames are. */
interface DrawStats {
  frames: number; draws: number; samples: number; lost: number; since: number; at: number;
}

declare global {
  interface Window { __shieldcareLive?: DrawStats }
}

const CHART_H = 170;

export const livePage: Page = (root, ctx) => {
  const me = ctx.me!;
  const feed = ctx.feed;
  const canOperate = atLeast(me.role, "caregiver");
  const canReset = atLeast(me.role, "supervisor");
  const msg = messageLine();

  // -- fault panel ----------------------------------------------------------------------------
  const faultWhat = h("p", { id: "fault-what", class: "fault-what" });
  const faultTodo = h("p", { id: "fault-todo" });
  const resetBtn = h("button", { type: "button", id: "btn-reset", class: "btn big warn" }, "Reset");
  const repairBtn = h("button", { type: "button", id: "btn-repair", class: "btn big" },
    "Repair (training)");
  const trainingTodo = h("div", { id: "fault-training", class: "fault-training", hidden: true },
    h("p", {}, "Training: the scenario broke something on purpose. As a technician would, " +
      "Repair first, then Reset."),
    canOperate ? repairBtn : null);
  const faultPanel = h("section", { id: "fault-panel", class: "fault-panel", role: "alert",
    "aria-labelledby": "fault-title", hidden: true },
    h("h2", { id: "fault-title" }, "The shield stopped"),
    h("h3", {}, "What happened"), faultWhat,
    h("h3", {}, "What to do"), faultTodo, trainingTodo,
    canReset ? resetBtn : h("p", { class: "hint" }, "Only a supervisor or an admin can reset."));

  // -- status ---------------------------------------------------------------------------------
  const stateBig = h("p", { id: "live-state", class: "state-big" }, "…");
  const step = h("p", { id: "live-step", class: "step" }, "");
  const stale = h("p", { id: "live-stale", class: "stale-note", hidden: true },
    "Not live: this is the last state known before the connection was lost.");
  const facts = h("dl", { class: "facts" });
  const board = h("p", { id: "board-link", class: "board-link" });
  const status = h("section", { class: "card status", "aria-labelledby": "live-state" },
    h("h2", { class: "sr-only" }, "Where the shield is"), stateBig, step, stale, facts, board);

  // -- controls -------------------------------------------------------------------------------
  const hatchBtn = h("button", { type: "button", id: "btn-hatch", class: "btn big hatch",
    "aria-pressed": "false" }, "Hip hatch");
  const patientSel = h("select", { id: "fit-patient", required: true });
  const strategySel = h("select", { id: "fit-strategy" },
    h("option", { value: "favic" }, "FAVIC — fuzzy adaptive (recommended)"),
    h("option", { value: "avic" }, "AVIC — adaptive"),
    h("option", { value: "cic" }, "CIC — constant impedance"));
  const targetIn = h("input", { id: "fit-target", type: "number", min: 3, max: 8, step: 0.1,
    value: "6.0", inputmode: "decimal" });
  const targetHint = "3–8 N";
  const raiseBtn = h("button", { type: "button", id: "btn-raise", class: "btn big cmd" }, "Raise");
  const fitBtn = h("button", { type: "button", id: "btn-fit", class: "btn big cmd primary" }, "Fit");
  const retractBtn = h("button", { type: "button", id: "btn-retract", class: "btn big cmd" },
    "Retract");
  const patientField = field("Patient", patientSel);
  const virtualNote = h("p", { id: "fit-virtual", class: "fit-virtual", hidden: true });
  const fitForm = h("fieldset", { class: "fit-form" },
    h("legend", {}, "Before a fit"),
    patientField, virtualNote,
    field("Strategy", strategySel),
    field("Target force, N", targetIn, targetHint));
  const controls = h("section", { class: "card controls", "aria-label": "Shield controls" },
    h("div", { class: "hatch-row" }, hatchBtn),
    fitForm,
    h("div", { class: "cmd-row" }, raiseBtn, fitBtn, retractBtn),
    canOperate ? null : h("p", { class: "hint" }, "You are signed in as a viewer: you can " +
      "watch and use the E-STOP; a caregiver operates the shield."),
    msg.el);

  // -- drawing and charts ---------------------------------------------------------------------
  const shield = new ShieldView();
  const drawing = h("section", { class: "card drawing", "aria-label": "The shield" },
    h("h2", {}, "The shield"), shield.el, bandLegend());
  const charts: Chart[] = [];
  const jointHeads: HTMLElement[] = [];
  const chartBox = h("section", { class: "charts", "aria-label": "Force of each joint" });
  for (let j = 1; j <= 4; j++) {
    const head = h("h3", { class: "joint-head", id: `joint-${j}-status`, "data-phase": "idle" },
      `Joint ${j}`);
    const plotEl = h("div", { class: "plot", role: "img",
      "aria-label": `Joint ${j}: force against the target over the last seconds` });
    chartBox.append(h("div", { class: "card chart", id: `chart-${j}` }, head, plotEl));
    jointHeads.push(head);
    charts.push(forceChart(plotEl, j, 400, CHART_H));
  }
  const events = h("ul", { class: "events", id: "live-events" });
  const eventsCard = h("section", { class: "card", "aria-labelledby": "events-title" },
    h("h2", { id: "events-title" }, "Recent events"), events);

  root.append(h("div", { class: "live" }, faultPanel,
    h("div", { class: "live-top" }, status, controls),
    h("div", { class: "live-main" }, drawing, chartBox), eventsCard));

  // -- data -----------------------------------------------------------------------------------
  let patients: Patient[] = [];
  let busy = false;
  let hatchFromBoard = false;
  let targetMax = 8;

  function fillPatients(): void {
    const chosen = patientSel.value;
    fill(patientSel,
      h("option", { value: "" }, patients.length ? "— choose the patient —" : "— no patient yet —"),
      patients.map((p) => h("option", { value: p.identifier },
        `${p.name} (${p.identifier}${p.bed ? `, bed ${p.bed}` : ""})`)));
    if (chosen) patientSel.value = chosen;
  }
  get<Patient[]>("/patients?limit=1000").then((ps) => { patients = ps; fillPatients(); },
    () => undefined);
  get<{ limits: Record<string, number>; params: { strategy: string } }>("/control/settings")
    .then((s) => {
      const lo = s.limits.target_min_n ?? 3;
      targetMax = s.limits.target_max_n ?? 8;
      targetIn.min = String(lo);
      targetIn.max = String(targetMax);
      const hint = targetIn.getAttribute("aria-describedby");
      const hintEl = hint ? document.getElementById(hint) : null;
      if (hintEl) hintEl.textContent = `${lo}–${targetMax} N on this shield`;
      if (Number(targetIn.value) > targetMax) targetIn.value = targetMax.toFixed(1);
      strategySel.value = s.params.strategy;
    }, () => undefined);
  get<{ source: string }>("/bed/hatch").then((b) => { hatchFromBoard = b.source === "board"; },
    () => undefined);
  let boardText = "";
  get<{ identity: { kind?: string; firmware?: string; board_id?: string } | null }>("/board")
    .then((b) => {
      const id = b.identity;
      boardText = id ? `${id.kind === "sim" ? "simulator" : id.kind ?? "board"}` +
        `${id.firmware ? `, firmware ${id.firmware}` : ""}` : "";
      if (feed.state) drawState(feed.state);
    }, () => undefined);

  patientSel.addEventListener("change", () => {
    const p = patients.find((x) => x.identifier === patientSel.value);
    if (p?.target_n) targetIn.value = Math.min(p.target_n, targetMax).toFixed(1);
  });

  // -- commands -------------------------------------------------------------------------------
  async function command(name: string, body?: unknown): Promise<void> {
    busy = true;
    if (feed.state) drawState(feed.state);
    msg.clear();
    try {
      const s = await post<ShieldState>(`/commands/${name}`, body,
        { headers: { "Idempotency-Key": idemKey(name) } });
      feed.setState(s);
    } catch (e) {
      msg.error((e as ApiError).message);
      void feed.refreshState();
    } finally {
      busy = false;
      if (feed.state) drawState(feed.state);
    }
  }
  raiseBtn.addEventListener("click", () => void command("raise"));
  retractBtn.addEventListener("click", () => void command("retract"));
  resetBtn.addEventListener("click", () => void command("reset"));
  fitBtn.addEventListener("click", () => {
    if (feed.state?.training) { // the virtual patient: no clinical record is chosen
      const target = clampTarget(Number(targetIn.value));
      targetIn.value = target.toFixed(1);
      void command("fit", { strategy: strategySel.value, target_n: target });
      return;
    }
    if (!patientSel.value) {
      msg.error(patients.length ? "Choose the patient first." :
        "Add the patient first (Patients page), then choose them here.");
      patientSel.focus();
      return;
    }
    const target = clampTarget(Number(targetIn.value));
    targetIn.value = target.toFixed(1);
    void command("fit", { patient: patientSel.value, strategy: strategySel.value,
      target_n: target });
  });
  repairBtn.addEventListener("click", async () => {
    msg.clear();
    repairBtn.disabled = true;
    try {
      await post("/training/repair");
      msg.ok("Repaired: now Reset.");
      await feed.refreshState();
    } catch (e) {
      msg.error((e as ApiError).message);
    } finally {
      repairBtn.disabled = false;
    }
  });
  hatchBtn.addEventListener("click", async () => {
    const open = !(feed.state?.hatch_open ?? false);
    msg.clear();
    hatchBtn.disabled = true;
    try {
      await put("/bed/hatch", { open });
      await feed.refreshState();
    } catch (e) {
      msg.error((e as ApiError).message);
    } finally {
      hatchBtn.disabled = false;
      if (feed.state) drawState(feed.state);
    }
  });

  // -- drawing the state ----------------------------------------------------------------------
  let trainingOn: string | null = null; // the run whose strategy the form took
  function drawTraining(s: ShieldState): void {
    const t = s.training ?? null;
    patientField.hidden = !!t;
    virtualNote.hidden = !t;
    if (!t) {
      trainingOn = null;
      return;
    }
    const key = `${t.started_event}`;
    if (trainingOn !== key) {
      trainingOn = key;
      if (t.strategy) strategySel.value = t.strategy;
    }
    const lastFault = [...feed.events].reverse().find((e) => e.kind === "scenario" &&
      e.id > t.started_event);
    fill(virtualNote,
      h("strong", {}, `Virtual patient ${t.patient}${t.bmi !== null ? ` (BMI ${t.bmi.toFixed(1)})`
        : ""}`), " — training, no clinical record. ",
      h("span", { id: "fit-virtual-fired", "data-fired": t.fired },
        firedWords(t.fired, t.steps),
        t.fired && lastFault ? `: ${lastFault.message}` : ""), ".");
  }

  function drawState(s: ShieldState): void {
    drawTraining(s);
    stateBig.textContent = stateWords(s.state);
    stateBig.dataset.state = s.state;
    step.textContent = s.step;
    const patient = patients.find((p) => p.identifier === s.patient);
    fill(facts,
      h("dt", {}, "Patient"), h("dd", { id: "live-patient" },
        s.patient ? (patient ? `${patient.name} (${s.patient})` : s.patient) : "—",
        s.training ? h("span", { class: "tag" }, "virtual") : null),
      h("dt", {}, "Strategy"), h("dd", {}, s.strategy.toUpperCase()),
      h("dt", {}, "Target"), h("dd", {}, `${num(s.target_n, 1)} N`),
      h("dt", {}, "Air supply"), h("dd", {}, s.supply_kpa === null ? "—" : `${num(s.supply_kpa, 0)} kPa`));
    board.textContent = s.board_connected
      ? `Control box: connected${boardText ? ` (${boardText})` : ""}` +
        (s.board_needs_ack ? " — waiting for its start-up check" : "")
      : "Control box: NOT connected — check its cable";
    board.dataset.ok = String(s.board_connected);
    const lost = connectionLost();
    stale.hidden = !lost;
    stateBig.classList.toggle("stale", lost);
    const may = (c: string) => canOperate && !busy && !lost && s.available.includes(c);
    raiseBtn.disabled = !may("raise");
    fitBtn.disabled = !may("fit");
    retractBtn.disabled = !may("retract");
    resetBtn.disabled = busy || !s.available.includes("reset");
    const fitting = s.state === "fitting" || s.state === "fitted";
    fitForm.disabled = !canOperate || fitting;
    hatchBtn.textContent = s.hatch_open ? "Hip hatch: open — close it" : "Hip hatch: closed — open it";
    hatchBtn.setAttribute("aria-pressed", String(s.hatch_open));
    hatchBtn.dataset.open = String(s.hatch_open);
    hatchBtn.disabled = !canOperate || hatchFromBoard;
    if (hatchFromBoard) hatchBtn.title = "This bed reports its hatch itself";
    const faulted = s.state === "fault" || s.state === "estop";
    faultPanel.hidden = !faulted;
    if (faulted) {
      const f = s.fault ?? { code: s.state === "estop" ? "estop" : "unknown",
        message: s.step, joint: null };
      faultWhat.textContent = f.message + (f.joint ? ` (joint ${f.joint})` : "");
      faultTodo.textContent = faultAdvice(f, me.role);
      faultPanel.dataset.code = f.code;
    }
    trainingTodo.hidden = !faulted || !s.training;
    s.joint_phase.forEach((phase, i) => {
      jointHeads[i].dataset.phase = phase;
      jointHeads[i].dataset.fitted = String(jointFitted(phase));
    });
    heads(s);
  }

  function heads(s: ShieldState | null): void {
    for (let j = 0; j < 4; j++) {
      const phase = s?.joint_phase[j] ?? "idle";
      const f = feed.ring.last(j + 1);
      const active = s && s.joint === j + 1 && s.state === "fitting" ? " ◀ now" : "";
      jointHeads[j].textContent = `Joint ${j + 1} · ${phaseWords(phase)} · ${num(f, 2)} N${active}`;
    }
  }

  const offState = feed.onState(drawState);
  const offConn = onConnection(() => { if (feed.state) drawState(feed.state); });
  const offEvent = feed.onEvent(() => drawEvents());
  function drawEvents(): void {
    fill(events, feed.events.slice(-8).reverse().map((e) =>
      h("li", { "data-kind": e.kind },
        h("span", { class: "ev-kind" }, e.kind), " ", e.message)));
  }
  drawEvents();

  // -- animation frames: draw what arrived since the last frame -------------------------------
  const stats: DrawStats = {
    frames: 0, draws: 0, samples: 0, lost: 0, since: performance.now(), at: performance.now(),
  };
  window.__shieldcareLive = stats;
  let lastTotal = -1;
  let lastHeads = 0;
  let raf = 0;
  const frame = (now: number) => {
    raf = requestAnimationFrame(frame);
    stats.frames++;
    stats.samples = feed.received;
    stats.lost = feed.lost;
    stats.at = performance.now();
    const ring = feed.ring;
    if (ring.total === lastTotal) return;
    lastTotal = ring.total;
    const cols = ring.view();
    for (let j = 0; j < 4; j++) charts[j].setData(cols[COL_T], cols[j + 1], cols[COL_TARGET]);
    const s = feed.latest;
    if (s) shield.update(s.a, s.f, s.state);
    if (now - lastHeads > 200) { // the numbers in words: 5 times a second is readable
      lastHeads = now;
      heads(feed.state);
    }
    stats.draws++;
  };
  raf = requestAnimationFrame(frame);
  const ro = new ResizeObserver(() => {
    for (const c of charts) {
      const w = (c.plot.root.parentElement?.clientWidth ?? 400) - 4;
      c.resize(Math.max(200, w));
    }
  });
  ro.observe(chartBox);

  return () => {
    cancelAnimationFrame(raf);
    ro.disconnect();
    offState();
    offConn();
    offEvent();
    for (const c of charts) c.destroy();
    delete window.__shieldcareLive;
  };
};
