// Settings: the controller's strategy and parameters and the safety limits (a supervisor
// changes them, everyone reads them), users and API keys (admin).

import { ApiError, del, get, patch, post, put } from "../api";
import type { Ctx, Page } from "../app";
import { field, fill, h, messageLine } from "../dom";
import { atLeast, ROLES, when } from "../format";

interface Schema {
  type?: string;
  enum?: string[];
  $ref?: string;
  properties?: Record<string, Schema>;
  description?: string;
  minimum?: number;
  maximum?: number;
  exclusiveMinimum?: number;
  exclusiveMaximum?: number;
  $defs?: Record<string, Schema>;
}

type Json = Record<string, unknown>;

const GROUPS: [string, string][] = [
  ["impedance", "Impedance law (FAVIC / AVIC / CIC)"],
  ["pid", "Inner position loop (PID)"],
  ["sequencer", "Fitting sequence"],
];

function resolve(s: Schema, root: Schema): Schema {
  if (s.$ref) return root.$defs?.[s.$ref.replace("#/$defs/", "")] ?? s;
  return s;
}

function input(name: string, s: Schema, value: unknown, readOnly: boolean): HTMLElement {
  if (s.enum) {
    const sel = h("select", { name, disabled: readOnly },
      s.enum.map((v) => h("option", { value: v }, v.toUpperCase())));
    sel.value = String(value);
    return sel;
  }
  if (s.type === "boolean") {
    return h("input", { name, type: "checkbox", checked: value === true, disabled: readOnly });
  }
  const min = s.minimum ?? s.exclusiveMinimum;
  const max = s.maximum ?? s.exclusiveMaximum;
  return h("input", { name, type: "number", step: s.type === "integer" ? 1 : "any",
    min: min ?? null, max: max ?? null, value: String(value), disabled: readOnly,
    inputmode: "decimal" });
}

function readInput(el: HTMLInputElement | HTMLSelectElement): unknown {
  if (el instanceof HTMLInputElement && el.type === "checkbox") return el.checked;
  if (el instanceof HTMLInputElement && el.type === "number") return Number(el.value);
  return el.value;
}

function bounds(s: Schema): string {
  const lo = s.minimum !== undefined ? `≥ ${s.minimum}` : s.exclusiveMinimum !== undefined
    ? `> ${s.exclusiveMinimum}` : "";
  const hi = s.maximum !== undefined ? `≤ ${s.maximum}` : s.exclusiveMaximum !== undefined
    ? `< ${s.exclusiveMaximum}` : "";
  return [s.description, [lo, hi].filter(Boolean).join(", ")].filter(Boolean).join(" · ");
}

function controllerSection(ctx: Ctx): HTMLElement {
  const canEdit = atLeast(ctx.me!.role, "supervisor");
  const msg = messageLine();
  const body = h("div", {}, h("p", {}, "Loading…"));
  const sec = h("section", { class: "card", "aria-labelledby": "ctl-title" },
    h("h2", { id: "ctl-title" }, "Controller"),
    canEdit ? h("p", { class: "hint" }, "A change applies from the next fit; it is refused " +
      "while a fit is in progress.") : h("p", { class: "hint" }, "A supervisor changes these."),
    body, msg.el);

  async function load(): Promise<void> {
    try {
      const [cur, schema] = await Promise.all([
        get<{ params: Json; limits: Record<string, number>; editable_limits: string[] }>(
          "/control/settings"),
        get<Schema>("/control/settings/schema"),
      ]);
      draw(cur, schema);
    } catch (e) {
      fill(body, h("p", {}, (e as ApiError).message));
    }
  }

  function draw(cur: { params: Json; limits: Record<string, number>; editable_limits: string[] },
    schema: Schema): void {
    const props = schema.properties ?? {};
    const strategy = input("strategy", resolve(props.strategy ?? {}, schema), cur.params.strategy,
      !canEdit);
    strategy.id = "ctl-strategy";
    const inputs: { group: string; key: string; el: HTMLInputElement | HTMLSelectElement;
      was: unknown }[] = [];
    const groups = GROUPS.map(([g, title]) => {
      const gs = resolve(props[g] ?? {}, schema);
      const values = (cur.params[g] ?? {}) as Json;
      const rows = Object.entries(gs.properties ?? {}).map(([k, s]) => {
        const el = input(`${g}.${k}`, s, values[k], !canEdit) as HTMLInputElement;
        inputs.push({ group: g, key: k, el, was: values[k] });
        return field(k, el, bounds(s));
      });
      return h("details", { class: "group" }, h("summary", {}, title), h("div", { class: "grid-form" },
        rows));
    });
    const limitRows = cur.editable_limits.map((k) => {
      const el = h("input", { name: `limits.${k}`, type: "number", step: "any",
        value: String(cur.limits[k]), disabled: !canEdit, inputmode: "decimal" });
      inputs.push({ group: "limits", key: k, el, was: cur.limits[k] });
      return field(k, el);
    });
    const fixed = Object.entries(cur.limits).filter(([k]) => !cur.editable_limits.includes(k))
      .map(([k, v]) => h("li", {}, `${k}: ${v}`));
    const save = h("button", { type: "submit", class: "btn primary", disabled: !canEdit },
      "Save the changes");
    const form = h("form", { id: "ctl-form" },
      field("Strategy", strategy, "the force-control law of the next fits"),
      groups,
      h("details", { class: "group" }, h("summary", {}, "Safety limits"),
        h("div", { class: "grid-form" }, limitRows),
        h("p", { class: "hint" }, "Fixed (engineering constants):"), h("ul", { class: "small" }, fixed)),
      canEdit ? save : null);
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      msg.clear();
      const params: Json = {};
      const limits: Record<string, number> = {};
      if ((strategy as HTMLSelectElement).value !== cur.params.strategy) {
        params.strategy = (strategy as HTMLSelectElement).value;
      }
      for (const i of inputs) {
        const v = readInput(i.el);
        if (v === i.was) continue;
        if (i.group === "limits") limits[i.key] = v as number;
        else ((params[i.group] ??= {}) as Json)[i.key] = v;
      }
      const change: Json = {};
      if (Object.keys(params).length) change.params = params;
      if (Object.keys(limits).length) change.limits = limits;
      if (!Object.keys(change).length) {
        msg.ok("Nothing changed.");
        return;
      }
      save.disabled = true;
      try {
        const r = await put<{ changed: Record<string, unknown[]> }>("/control/settings", change);
        const what = Object.entries(r.changed).map(([k, [a, b]]) => `${k}: ${a} → ${b}`);
        msg.ok(`Saved. ${what.join("; ")}`);
        await load();
      } catch (e) {
        msg.error((e as ApiError).message);
      } finally {
        save.disabled = false;
      }
    });
    fill(body, form);
  }

  void load();
  return sec;
}

interface User { id: number; name: string; role: string; disabled: boolean; created_at: string }
interface Key {
  id: number; name: string; prefix: string; scope: string; created_by: number | null;
  created_at: string; revoked_at: string | null; last_used_at: string | null;
}

function usersSection(ctx: Ctx): HTMLElement {
  const msg = messageLine();
  const tbody = h("tbody");
  const name = h("input", { id: "new-user-name", required: true, autocomplete: "off",
    autocapitalize: "none" });
  const password = h("input", { id: "new-user-password", type: "password", required: true,
    minlength: 10, autocomplete: "new-password" });
  const role = h("select", { id: "new-user-role" }, ROLES.map((r) => h("option", { value: r }, r)));
  role.value = "caregiver";
  const add = h("form", { class: "grid-form", "aria-label": "Add a user" },
    field("Name", name), field("Password", password, "at least 10 characters"),
    field("Role", role), h("div", { class: "filter-go" },
      h("button", { type: "submit", class: "btn primary" }, "Add the user")));

  async function load(): Promise<void> {
    try {
      const r = await get<{ users: User[] }>("/users");
      fill(tbody, r.users.map(row));
    } catch (e) {
      msg.error((e as ApiError).message);
    }
  }

  function row(u: User): HTMLTableRowElement {
    const sel = h("select", { "aria-label": `Role of ${u.name}` },
      ROLES.map((r) => h("option", { value: r }, r)));
    sel.value = u.role;
    const dis = h("input", { type: "checkbox", checked: u.disabled,
      "aria-label": `${u.name} disabled` });
    const pw = h("input", { type: "password", placeholder: "new password", minlength: 10,
      autocomplete: "new-password", "aria-label": `New password for ${u.name}` });
    const change = async (body: Json, what: string) => {
      msg.clear();
      try {
        await patch(`/users/${u.id}`, body);
        msg.ok(`${u.name}: ${what}.`);
      } catch (e) {
        msg.error((e as ApiError).message);
      }
      await load();
    };
    sel.addEventListener("change", () => void change({ role: sel.value }, `role ${sel.value}`));
    dis.addEventListener("change", () => void change({ disabled: dis.checked },
      dis.checked ? "disabled" : "enabled"));
    const setPw = h("button", { type: "button", class: "btn small", onclick: () => {
      if (pw.value) void change({ password: pw.value }, "new password set");
    } }, "Set");
    return h("tr", { "data-user": u.name },
      h("td", {}, u.name, u.id === ctx.me!.id ? " (you)" : ""), h("td", {}, sel),
      h("td", {}, h("label", { class: "check" }, dis, "disabled")),
      h("td", { class: "actions" }, pw, setPw), h("td", {}, when(u.created_at)));
  }

  add.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    msg.clear();
    try {
      await post("/users", { name: name.value.trim(), password: password.value, role: role.value });
      msg.ok(`${name.value.trim()} added as ${role.value}.`);
      name.value = "";
      password.value = "";
      await load();
    } catch (e) {
      msg.error((e as ApiError).message);
    }
  });
  void load();
  return h("section", { class: "card", "aria-labelledby": "users-title" },
    h("h2", { id: "users-title" }, "Users"),
    h("table", { class: "table", id: "users-table" },
      h("caption", { class: "sr-only" }, "Users"),
      h("thead", {}, h("tr", {}, ["Name", "Role", "Access", "Password", "Since"].map((c) =>
        h("th", { scope: "col" }, c)))), tbody),
    add, msg.el);
}

function keysSection(): HTMLElement {
  const msg = messageLine();
  const tbody = h("tbody");
  const secretBox = h("div", { id: "key-secret", class: "secret", hidden: true, role: "status" });
  const name = h("input", { id: "new-key-name", required: true, autocomplete: "off",
    autocapitalize: "none", placeholder: "e.g. bed-7" });
  const scope = h("select", { id: "new-key-scope" },
    h("option", { value: "operate" }, "operate — raise, fit, retract, hatch, E-STOP"),
    h("option", { value: "read" }, "read — state and events only"));
  const add = h("form", { class: "grid-form", "aria-label": "Create an API key" },
    field("Name", name), field("Scope", scope), h("div", { class: "filter-go" },
      h("button", { type: "submit", class: "btn primary" }, "Create the key")));

  async function load(): Promise<void> {
    try {
      const r = await get<{ api_keys: Key[] }>("/api-keys");
      fill(tbody, r.api_keys.length ? r.api_keys.map((k) => h("tr", { "data-key": k.name },
        h("td", {}, k.name), h("td", {}, h("code", {}, `${k.prefix}…`)), h("td", {}, k.scope),
        h("td", {}, when(k.last_used_at)),
        h("td", {}, k.revoked_at ? `revoked ${when(k.revoked_at)}` : "active"),
        h("td", {}, k.revoked_at ? null : h("button", { type: "button", class: "btn small danger",
          onclick: async () => {
            if (!confirm(`Revoke the key ${k.name}? Whatever uses it stops working at once.`)) return;
            try {
              await del(`/api-keys/${k.id}`);
              msg.ok(`${k.name} revoked.`);
            } catch (e) {
              msg.error((e as ApiError).message);
            }
            await load();
          } }, "Revoke"))))
        : h("tr", {}, h("td", { colspan: 6 }, "No API key.")));
    } catch (e) {
      msg.error((e as ApiError).message);
    }
  }

  add.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    msg.clear();
    try {
      const k = await post<Key & { secret: string }>("/api-keys",
        { name: name.value.trim(), scope: scope.value });
      const code = h("code", { class: "secret-value", tabindex: "0" }, k.secret);
      fill(secretBox, h("p", {}, h("strong", {}, `The key ${k.name}: `),
        "copy it now — it is shown only this once."), code);
      secretBox.hidden = false;
      name.value = "";
      await load();
    } catch (e) {
      msg.error((e as ApiError).message);
    }
  });
  void load();
  return h("section", { class: "card", "aria-labelledby": "keys-title" },
    h("h2", { id: "keys-title" }, "API keys (the bed controller)"),
    h("table", { class: "table", id: "keys-table" },
      h("caption", { class: "sr-only" }, "API keys"),
      h("thead", {}, h("tr", {}, ["Name", "Key", "Scope", "Last used", "Status", ""].map((c) =>
        h("th", { scope: "col" }, c)))), tbody),
    add, secretBox, msg.el);
}

export const settingsPage: Page = (root, ctx) => {
  root.append(h("h1", {}, "Settings"), controllerSection(ctx));
  if (atLeast(ctx.me!.role, "admin")) root.append(usersSection(ctx), keysSection());
  else root.append(h("p", { class: "hint" }, "An admin manages users and API keys."));
};
