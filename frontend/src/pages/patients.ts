// Patients: the list with a search, add (supervisor), edit (supervisor), remove (supervisor).

import { ApiError, del, get, patch, post, type Patient } from "../api";
import type { Page } from "../app";
import { field, fill, h, messageLine } from "../dom";
import { atLeast, num } from "../format";

type Fields = Record<"identifier" | "name" | "bed" | "height_cm" | "weight_kg" | "target_n" |
  "notes", HTMLInputElement | HTMLTextAreaElement>;

function patientForm(p: Patient | null): { el: HTMLFieldSetElement; fields: Fields } {
  const v = (x: unknown) => (x === null || x === undefined ? "" : String(x));
  const fields: Fields = {
    identifier: h("input", { name: "identifier", required: true, maxlength: 64,
      pattern: "[A-Za-z0-9._\\-]+", value: v(p?.identifier), disabled: p !== null,
      autocapitalize: "characters" }),
    name: h("input", { name: "name", required: true, maxlength: 200, value: v(p?.name) }),
    bed: h("input", { name: "bed", maxlength: 64, value: v(p?.bed) }),
    height_cm: h("input", { name: "height_cm", type: "number", min: 50, max: 250, step: 1,
      value: v(p?.height_cm), inputmode: "numeric" }),
    weight_kg: h("input", { name: "weight_kg", type: "number", min: 10, max: 400, step: 0.1,
      value: v(p?.weight_kg), inputmode: "decimal" }),
    target_n: h("input", { name: "target_n", type: "number", min: 3, max: 8, step: 0.1,
      value: v(p?.target_n), inputmode: "decimal" }),
    notes: h("textarea", { name: "notes", maxlength: 4000, rows: 2 }, v(p?.notes)),
  };
  const el = h("fieldset", { class: "grid-form" },
    h("legend", {}, p ? `Edit ${p.name}` : "Add a patient"),
    field("Identifier", fields.identifier, p ? undefined : "the ward's id: letters, digits, . _ -"),
    field("Name", fields.name),
    field("Bed", fields.bed),
    field("Height, cm", fields.height_cm),
    field("Weight, kg", fields.weight_kg),
    field("Preferred target force, N", fields.target_n, "3–8 N; empty: 6 N"),
    field("Notes", fields.notes));
  return { el, fields };
}

function readForm(f: Fields, edit: boolean): Record<string, unknown> {
  const text = (x: HTMLInputElement | HTMLTextAreaElement) => x.value.trim() || null;
  const number = (x: HTMLInputElement | HTMLTextAreaElement) =>
    x.value.trim() === "" ? null : Number(x.value);
  const out: Record<string, unknown> = {
    name: f.name.value.trim(), bed: text(f.bed), height_cm: number(f.height_cm),
    weight_kg: number(f.weight_kg), target_n: number(f.target_n), notes: text(f.notes),
  };
  if (!edit) {
    out.identifier = f.identifier.value.trim();
    for (const k of Object.keys(out)) if (out[k] === null) delete out[k];
  }
  return out;
}

export const patientsPage: Page = (root, ctx) => {
  const canEdit = atLeast(ctx.me!.role, "supervisor");
  const msg = messageLine();
  const search = h("input", { id: "patient-search", type: "search", placeholder: "name, id or bed",
    "aria-label": "Search patients" });
  const tbody = h("tbody");
  const table = h("table", { class: "table", id: "patients-table" },
    h("caption", { class: "sr-only" }, "Patients"),
    h("thead", {}, h("tr", {}, ["Identifier", "Name", "Bed", "Height", "Weight", "BMI",
      "Target", ""].map((c) => h("th", { scope: "col" }, c)))),
    tbody);
  const editor = h("div", { id: "patient-editor" });
  const addBtn = h("button", { type: "button", class: "btn primary", id: "btn-add-patient" },
    "Add a patient");
  root.append(h("section", { class: "card", "aria-labelledby": "patients-title" },
    h("div", { class: "row spread" }, h("h1", { id: "patients-title" }, "Patients"),
      canEdit ? addBtn : null),
    h("div", { class: "row" }, search), msg.el, editor, table,
    canEdit ? null : h("p", { class: "hint" }, "A supervisor adds and edits patients.")));

  let all: Patient[] = [];
  let seq = 0;
  async function load(): Promise<void> {
    const q = search.value.trim();
    const mine = ++seq;
    try {
      const list = await get<Patient[]>(`/patients?limit=1000${q ? `&q=${encodeURIComponent(q)}` : ""}`);
      if (mine !== seq) return;
      all = list;
      draw();
    } catch (e) {
      msg.error((e as ApiError).message);
    }
  }

  function matches(p: Patient, q: string): boolean {
    if (!q) return true;
    const hay = `${p.identifier} ${p.name} ${p.bed ?? ""}`.toLowerCase();
    return q.toLowerCase().split(/\s+/).every((w) => hay.includes(w));
  }

  function draw(): void {
    const q = search.value.trim();
    const shown = all.filter((p) => matches(p, q)); // also when the server does not filter
    fill(tbody, shown.length ? shown.map((p) => h("tr", { "data-id": p.identifier },
      h("td", {}, p.identifier), h("td", {}, p.name), h("td", {}, p.bed ?? "—"),
      h("td", {}, p.height_cm ? `${num(p.height_cm, 0)} cm` : "—"),
      h("td", {}, p.weight_kg ? `${num(p.weight_kg, 1)} kg` : "—"),
      h("td", {}, num(p.bmi ?? null, 1)),
      h("td", {}, p.target_n ? `${num(p.target_n, 1)} N` : "6.0 N"),
      h("td", { class: "actions" },
        h("a", { class: "btn small", href: `#/history/${encodeURIComponent(p.identifier)}` },
          "History"),
        canEdit ? h("button", { type: "button", class: "btn small", "aria-label": `Edit ${p.name}`,
          onclick: () => edit(p) }, "Edit") : null)))
      : h("tr", {}, h("td", { colspan: 8 }, q ? "No patient matches." : "No patient yet.")));
  }

  function edit(p: Patient | null): void {
    msg.clear();
    const { el, fields } = patientForm(p);
    const save = h("button", { type: "submit", class: "btn primary" }, p ? "Save" : "Add");
    const cancel = h("button", { type: "button", class: "btn", onclick: () => fill(editor) },
      "Cancel");
    const remove = p ? h("button", { type: "button", class: "btn danger", onclick: async () => {
      if (!confirm(`Remove ${p.name} (${p.identifier}) from the list? Their sessions stay.`)) return;
      try {
        await del(`/patients/${encodeURIComponent(p.identifier)}`);
        fill(editor);
        msg.ok(`${p.name} removed.`);
        await load();
      } catch (e) {
        msg.error((e as ApiError).status === 405 || (e as ApiError).status === 404
          ? "Removing patients is not available on this service." : (e as ApiError).message);
      }
    } }, "Remove") : null;
    const form = h("form", { class: "editor card inset", id: "patient-form" }, el,
      h("div", { class: "row" }, save, cancel, remove));
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      save.disabled = true;
      try {
        if (p) {
          await patch(`/patients/${encodeURIComponent(p.identifier)}`, readForm(fields, true));
          msg.ok(`${fields.name.value} saved.`);
        } else {
          await post("/patients", readForm(fields, false));
          msg.ok(`${fields.name.value} added.`);
        }
        fill(editor);
        await load();
      } catch (e) {
        msg.error((e as ApiError).message);
      } finally {
        save.disabled = false;
      }
    });
    fill(editor, form);
    (p ? fields.name : fields.identifier).focus();
  }

  addBtn.addEventListener("click", () => edit(null));
  let timer = 0;
  search.addEventListener("input", () => {
    draw();
    window.clearTimeout(timer);
    timer = window.setTimeout(() => void load(), 250);
  });
  void load();
  return () => window.clearTimeout(timer);
};
