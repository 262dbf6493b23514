// The debrief of the current or last training run (GET /training/debrief): the reaction time,
// the scripted faults that fired, what the safety supervisor did, what the trainee did, and
// the whole timeline — in a trainer's words. Re-read on every live event while it is open.

import { ApiError, get } from "../api";
import type { Ctx } from "../app";
import { fill, h, messageLine } from "../dom";
import {
  commandWords, firedWords, outcomeWords, reactionWords, relWords, speedWords, supervisorWords,
  whoWords, type Reaction, type TrainingInfo,
} from "../training";

interface Item { t_s: number; kind: string; who: string; what: string }
interface Debrief {
  training: TrainingInfo | null;
  fit_started: boolean;
  fired: Item[];
  supervisor: (Item & { code: string | null; joint?: number | null })[];
  actions: (Item & { command: string | null; to?: string; refused?: boolean })[];
  reaction: Reaction | null;
  reaction_from: string | null;
  outcome: string | null;
  timeline: Item[];
}

const KIND_WORDS: Record<string, string> = {
  scenario: "scripted fault", trip: "safety", fault: "fault", state: "state", board: "control box",
  sequencer: "controller", session_start: "session", session_end: "session", refused: "refused",
};

export function debriefView(root: HTMLElement, ctx: Ctx): () => void {
  const msg = messageLine();
  const refresh = h("button", { type: "button", class: "btn", id: "btn-debrief-refresh" },
    "Refresh");
  const summary = h("dl", { class: "facts", id: "debrief-summary" });
  const reactionNum = h("p", { class: "reaction-num", id: "debrief-reaction-s" }, "—");
  const reactionText = h("p", { id: "debrief-reaction-text" });
  const reaction = h("section", { class: "card reaction", id: "debrief-reaction",
    "aria-labelledby": "reaction-title" },
    h("h2", { id: "reaction-title" }, "Reaction time"), reactionNum, reactionText);
  const fired = h("ol", { class: "debrief-list", id: "debrief-fired" });
  const firedHead = h("h2", { id: "fired-title" }, "Scripted faults");
  const supervisor = h("ol", { class: "debrief-list", id: "debrief-supervisor" });
  const actions = h("ol", { class: "debrief-list", id: "debrief-actions" });
  const timeline = h("tbody");
  const body = h("div", { id: "debrief-body", hidden: true },
    h("div", { class: "debrief-grid" },
      reaction,
      h("section", { class: "card", "aria-labelledby": "fired-title" }, firedHead, fired),
      h("section", { class: "card", "aria-labelledby": "sup-title" },
        h("h2", { id: "sup-title" }, "What the safety supervisor did"), supervisor),
      h("section", { class: "card", "aria-labelledby": "act-title" },
        h("h2", { id: "act-title" }, "What the trainee did"), actions)),
    h("section", { class: "card", "aria-labelledby": "tl-title" },
      h("h2", { id: "tl-title" }, "Timeline"),
      h("p", { class: "hint" }, "Times are the simulator's, from the fit command. At ×2 or ×4 " +
        "the simulator runs faster than the clock; the reaction time above is also given in " +
        "the trainee's own seconds."),
      h("table", { class: "table", id: "debrief-timeline" },
        h("caption", { class: "sr-only" }, "Everything that happened, in order"),
        h("thead", {}, h("tr", {}, ["When", "What", "Who", "Details"].map((c) =>
          h("th", { scope: "col" }, c)))),
        timeline)));
  root.append(
    h("section", { class: "card", "aria-labelledby": "debrief-title" },
      h("div", { class: "row spread" }, h("h1", { id: "debrief-title" }, "Debrief"), refresh),
      summary, msg.el),
    body);

  function list(el: HTMLElement, items: HTMLElement[], none: string): void {
    fill(el, items.length ? items : h("li", { class: "hint" }, none));
  }

  function draw(d: Debrief): void {
    const t = d.training;
    const speed = t?.speed ?? 1;
    fill(summary,
      h("dt", {}, "Scenario"), h("dd", {}, t?.title ?? "—"),
      h("dt", {}, "Virtual patient"), h("dd", {}, t ? `${t.patient}` +
        `${t.bmi !== null && t.bmi !== undefined ? ` (BMI ${t.bmi.toFixed(1)})` : ""}` : "—"),
      h("dt", {}, "Speed"), h("dd", {}, speed === 1 ? "real time" : speedWords(speed)),
      h("dt", {}, "Faults"), h("dd", {}, firedWords(d.fired.length, t?.steps ?? d.fired.length)),
      h("dt", {}, "Outcome"), h("dd", { id: "debrief-outcome" },
        outcomeWords(d.outcome, d.fit_started)));
    reaction.dataset.state = d.reaction ? "reacted" : "waiting";
    reactionNum.textContent = d.reaction ? `${d.reaction.reaction_s.toFixed(2)} s` : "—";
    reactionText.textContent = reactionWords(d.reaction, d.reaction_from, speed);
    firedHead.textContent = `Scripted faults (${firedWords(d.fired.length,
      t?.steps ?? d.fired.length)})`;
    list(fired, d.fired.map((f) => h("li", {}, h("strong", {}, relWords(f.t_s)), ": ", f.what)),
      d.fit_started ? "None fired." : "None yet: the script starts with the fit.");
    list(supervisor, d.supervisor.map((s) => h("li", { "data-code": s.code ?? "" },
      h("strong", {}, relWords(s.t_s)), ": ", supervisorWords(s.code, s.joint),
      h("span", { class: "hint block" }, s.what))),
    "Nothing: the safety supervisor did not have to act.");
    list(actions, d.actions.map((a) => h("li", { "data-command": a.command ?? "",
      class: a.refused ? "refused" : null },
      h("strong", {}, relWords(a.t_s)), ": ", `${whoWords(a.who)} `,
      commandWords(a.command, a.refused))), "No action yet.");
    fill(timeline, d.timeline.map((e) => h("tr", { "data-kind": e.kind },
      h("td", { class: "nowrap" }, relWords(e.t_s)),
      h("td", {}, KIND_WORDS[e.kind] ?? e.kind),
      h("td", {}, whoWords(e.who)),
      h("td", {}, e.what))));
    body.hidden = false;
  }

  let timer = 0;
  let seq = 0;
  async function load(): Promise<void> {
    window.clearTimeout(timer);
    const mine = ++seq;
    try {
      const d = await get<Debrief>("/training/debrief");
      if (mine !== seq) return;
      msg.clear();
      draw(d);
    } catch (e) {
      if (mine !== seq) return;
      const err = e as ApiError;
      body.hidden = true;
      fill(summary);
      if (err.status === 404) msg.ok("No training run yet: start one on the “Set up a run” tab.");
      else msg.error(err.message);
    }
  }
  const soon = () => {
    window.clearTimeout(timer);
    timer = window.setTimeout(() => void load(), 400);
  };
  refresh.addEventListener("click", () => void load());
  const offEvent = ctx.feed.onEvent(soon);
  void load();
  return () => {
    window.clearTimeout(timer);
    seq++;
    offEvent();
  };
}
