// Training (issue 7): caregivers learn the shield on virtual patients. #/training sets a run up
// — a virtual patient (one of the paper's ten, Table 2, or a custom body), a strategy, a
// scenario with its scripted faults, a speed — and starts, repairs and stops it; the fit itself
// is done on the Live page, as on a real patient. #/training/debrief says what happened
// (debrief.ts), #/training/compare shows CIC, AVIC and FAVIC side by side (compare.ts).

import { ApiError, post, trainingScenarios as scenarios, type ShieldState } from "../api";
import type { Ctx, Page } from "../app";
import { field, fill, h, messageLine } from "../dom";
import { atLeast, stateWords } from "../format";
import {
  bannerText, faultWhen, firedWords, speedWords, type Scenario, type Scenarios, type TrainingInfo,
} from "../training";
import { compareView } from "./compare";
import { debriefView } from "./debrief";

const VIEWS: [string, string][] = [
  ["", "Set up a run"],
  ["debrief", "Debrief"],
  ["compare", "Compare strategies"],
];

/** The training page's own tabs (links: a reload or a bookmark opens the same view). */
function tabs(current: string): HTMLElement {
  return h("nav", { class: "subnav", "aria-label": "Training views" },
    VIEWS.map(([v, title]) => h("a", { href: v ? `#/training/${v}` : "#/training",
      class: "subnav-link", id: `tab-${v || "setup"}`,
      "aria-current": current === v ? "page" : null }, title)));
}

export const trainingPage: Page = (root, ctx, arg) => {
  const view = VIEWS.some(([v]) => v === arg) ? arg : "";
  root.append(tabs(view));
  if (view === "debrief") return debriefView(root, ctx);
  if (view === "compare") return compareView(root, ctx);
  return setupView(root, ctx);
};

function numberInput(id: string, min: number, max: number, step: number, value: number):
  HTMLInputElement {
  return h("input", { id, type: "number", min, max, step, value: String(value),
    inputmode: "decimal" });
}

function setupView(root: HTMLElement, ctx: Ctx): () => void {
  const me = ctx.me!;
  const feed = ctx.feed;
  const canOperate = atLeast(me.role, "caregiver");
  const msg = messageLine();

  // -- what runs now ------------------------------------------------------------------------
  const nowText = h("p", { id: "training-now", class: "state-line" });
  const nowFacts = h("dl", { class: "facts", id: "training-facts" });
  const repairBtn = h("button", { type: "button", id: "btn-training-repair", class: "btn" },
    "Repair what the scenario broke");
  const stopBtn = h("button", { type: "button", id: "btn-training-stop", class: "btn danger" },
    "Stop training");
  const stopHint = h("p", { class: "hint", id: "training-stop-hint" });
  const nowCard = h("section", { class: "card", id: "training-status",
    "aria-labelledby": "training-title" },
    h("h1", { id: "training-title" }, "Training on the simulator"),
    nowText, nowFacts,
    h("div", { class: "row" }, repairBtn, stopBtn,
      h("a", { class: "btn primary", href: "#/live", id: "training-go-live" }, "Go to Live"),
      h("a", { class: "btn", href: "#/training/debrief" }, "Debrief")),
    stopHint);

  // -- the run to start -----------------------------------------------------------------------
  const kindTable = h("input", { type: "radio", name: "train-kind", id: "train-kind-table2",
    value: "table2", checked: true });
  const kindCustom = h("input", { type: "radio", name: "train-kind", id: "train-kind-custom",
    value: "custom" });
  const patientSel = h("select", { id: "train-patient" });
  const bmiIn = numberInput("train-bmi", 15, 45, 0.1, 25);
  const stiffIn = numberInput("train-stiffness", 0.3, 3, 0.1, 1);
  const breathIn = numberInput("train-breathing", 0, 0.5, 0.005, 0.015);
  const asymIn = numberInput("train-asymmetry", -1, 1, 0.01, 0.03);
  const table2Box = h("div", { id: "train-table2" },
    field("Subject of Table 2", patientSel, "The paper's ten subjects, by BMI, sex and age."));
  const customBox = h("div", { id: "train-custom", class: "grid-form", hidden: true },
    field("BMI, kg/m²", bmiIn, "15–45"),
    field("Tissue stiffness, × normal", stiffIn, "0.3 (soft) – 3 (firm)"),
    field("Breathing, mm", breathIn, "0–0.5 mm of chest movement"),
    field("Left/right asymmetry, °", asymIn,
      "−1…1°: how much later the right sensor touches"));
  const bodySet = h("fieldset", { class: "train-body" },
    h("legend", {}, "Virtual patient"),
    h("div", { class: "row" },
      h("label", { class: "check" }, kindTable, "One of the ten (Table 2)"),
      h("label", { class: "check" }, kindCustom, "A custom body")),
    table2Box, customBox);
  const strategySel = h("select", { id: "train-strategy" },
    h("option", { value: "" }, "as in Settings"),
    h("option", { value: "favic" }, "FAVIC — fuzzy adaptive"),
    h("option", { value: "avic" }, "AVIC — adaptive"),
    h("option", { value: "cic" }, "CIC — constant impedance"));
  const scenarioSel = h("select", { id: "train-scenario" });
  const scenarioDesc = h("div", { id: "train-scenario-desc", class: "scenario-desc",
    "aria-live": "polite" });
  const speedSel = h("select", { id: "train-speed" });
  const startBtn = h("button", { type: "submit", id: "btn-training-start",
    class: "btn big primary" }, "Start training");
  const startHint = h("p", { class: "hint", id: "training-start-hint" });
  const form = h("form", { class: "card", id: "training-form", "aria-labelledby": "setup-run" },
    h("h2", { id: "setup-run" }, "A training run"),
    bodySet,
    h("div", { class: "grid-form" },
      field("Strategy", strategySel),
      field("Scenario", scenarioSel),
      field("Speed", speedSel, "×1 is real time; ×2 and ×4 for demonstrations")),
    scenarioDesc,
    h("div", { class: "row" }, startBtn),
    startHint,
    canOperate ? null : h("p", { class: "hint" }, "You are signed in as a viewer: a caregiver " +
      "starts and stops training."),
    msg.el);

  root.append(nowCard, form);

  let data: Scenarios | null = null;
  let busy = false;

  function drawScenario(): void {
    const s: Scenario | undefined = data?.scenarios.find((x) => x.id === scenarioSel.value);
    if (!s) {
      fill(scenarioDesc);
      return;
    }
    fill(scenarioDesc, h("p", {}, s.description),
      s.faults.length ? h("ul", { class: "fault-list" }, s.faults.map((f) =>
        h("li", {}, h("strong", {}, faultWhen(f)), `: ${f.what}`)))
        : h("p", { class: "hint" }, "No scripted fault."));
  }

  scenarios().then((d) => {
    data = d;
    fill(patientSel, d.patients.map((p) => h("option", { value: p.id },
      `${p.label} — BMI ${p.bmi.toFixed(1)}, ${p.sex}, ${p.age} years`)));
    fill(scenarioSel, d.scenarios.map((s) => h("option", { value: s.id }, s.title)));
    fill(speedSel, d.speeds.map((v) => h("option", { value: String(v) },
      v === 1 ? "×1 — real time" : `${speedWords(v)} — faster`)));
    const t = feed.state?.training;
    if (t) { // show what runs now
      if (d.patients.some((p) => p.id === t.patient)) patientSel.value = t.patient;
      scenarioSel.value = t.scenario;
      speedSel.value = String(t.speed);
      strategySel.value = t.strategy ?? "";
    }
    drawScenario();
  }, (e: ApiError) => msg.error(e.status === 404
    ? "Training is not available on this service." : e.message));

  scenarioSel.addEventListener("change", drawScenario);
  const drawKind = () => {
    const custom = kindCustom.checked;
    customBox.hidden = !custom;
    table2Box.hidden = custom;
  };
  kindTable.addEventListener("change", drawKind);
  kindCustom.addEventListener("change", drawKind);

  async function act(path: string, body?: unknown, done?: string): Promise<void> {
    busy = true;
    msg.clear();
    if (feed.state) draw(feed.state);
    try {
      await post(path, body);
      await feed.refreshState();
      if (done) msg.ok(done);
    } catch (e) {
      msg.error((e as ApiError).message);
    } finally {
      busy = false;
      if (feed.state) draw(feed.state);
    }
  }

  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    const body: Record<string, unknown> = {
      scenario: scenarioSel.value || "normal",
      speed: Number(speedSel.value || 1),
    };
    if (strategySel.value) body.strategy = strategySel.value;
    if (kindCustom.checked) {
      body.custom = { bmi: Number(bmiIn.value), stiffness_scale: Number(stiffIn.value),
        breathing_mm: Number(breathIn.value), asymmetry_deg: Number(asymIn.value) };
    } else {
      body.patient = patientSel.value || "person1";
    }
    void act("/training/start", body,
      "Training started. Go to Live: open the hatch, raise and fit as on a real patient.");
  });
  repairBtn.addEventListener("click", () => void act("/training/repair", undefined,
    "Repaired: sensors, cylinders, air supply and cable are as new. A reset is now possible."));
  stopBtn.addEventListener("click", () => void act("/training/stop", undefined,
    "Training ended: the shield is back in clinical use."));

  function draw(s: ShieldState): void {
    const t: TrainingInfo | null = s.training ?? null;
    nowCard.dataset.active = String(!!t);
    if (t) {
      nowText.textContent = `${bannerText(t)}.`;
      fill(nowFacts,
        h("dt", {}, "Scenario"), h("dd", {}, t.title),
        h("dt", {}, "Virtual patient"), h("dd", { id: "training-patient" },
          `${t.patient}${t.bmi !== null ? ` (BMI ${t.bmi.toFixed(1)})` : ""}`),
        h("dt", {}, "Strategy"), h("dd", {}, (t.strategy ?? s.strategy).toUpperCase()),
        h("dt", {}, "Speed"), h("dd", {}, t.speed === 1 ? "real time" : speedWords(t.speed)),
        h("dt", {}, "Faults"), h("dd", { id: "training-fired" }, firedWords(t.fired, t.steps)),
        h("dt", {}, "Shield"), h("dd", {}, stateWords(s.state)));
    } else {
      nowText.textContent = "Clinical use: no training runs now. Choose a virtual patient, a " +
        "scenario and a speed below, then Start.";
      fill(nowFacts);
    }
    const stowed = s.state === "stowed";
    repairBtn.disabled = !canOperate || busy || !t;
    stopBtn.disabled = !canOperate || busy || !t || !stowed;
    stopHint.textContent = t && !stowed ? "Training stops only while the shield is stowed: " +
      "retract it (after a fault: Repair, then Reset on Live)." : "";
    startBtn.disabled = !canOperate || busy || !stowed;
    startBtn.textContent = t ? "Start again with these choices" : "Start training";
    startHint.textContent = stowed ? "" : "A run starts only while the shield is stowed.";
  }
  const off = feed.onState(draw);
  return off;
}
