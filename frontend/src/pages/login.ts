// Sign in, and the first start: create the first admin (while the service has no user).

import { ApiError, get, post, setCsrf, type Me } from "../api";
import type { Ctx, Page } from "../app";
import { field, h, messageLine } from "../dom";

async function enter(ctx: Ctx, csrf: string): Promise<void> {
  setCsrf(csrf);
  const me = await get<Me>("/auth/me");
  ctx.signedIn(me, me.csrf_token ?? csrf);
}

export const loginPage: Page = (root, ctx) => {
  const name = h("input", { id: "login-name", name: "username", autocomplete: "username",
    required: true, autocapitalize: "none", spellcheck: "false" });
  const password = h("input", { id: "login-password", name: "password", type: "password",
    autocomplete: "current-password", required: true });
  const msg = messageLine();
  const submit = h("button", { type: "submit", class: "btn primary big" }, "Sign in");
  const form = h("form", { class: "card narrow", "aria-labelledby": "login-title" },
    h("h1", { id: "login-title" }, "Sign in"),
    field("Name", name), field("Password", password), submit, msg.el);
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    submit.disabled = true;
    msg.clear();
    post<{ csrf_token: string }>("/auth/login", { name: name.value.trim(), password: password.value },
      { quiet401: true })
      .then((r) => enter(ctx, r.csrf_token))
      .catch((e: ApiError) => {
        msg.error(e.status === 401 ? "Wrong name or password." : e.message);
        password.select();
      })
      .finally(() => { submit.disabled = false; });
  });
  root.append(h("div", { class: "center" }, form));
  name.focus();
};

export const setupPage: Page = (root, ctx) => {
  const name = h("input", { id: "setup-name", autocomplete: "username", required: true,
    autocapitalize: "none", spellcheck: "false", pattern: "[A-Za-z0-9._\\-@]{1,64}" });
  const password = h("input", { id: "setup-password", type: "password",
    autocomplete: "new-password", required: true, minlength: 10 });
  const again = h("input", { id: "setup-again", type: "password", autocomplete: "new-password",
    required: true, minlength: 10 });
  const msg = messageLine();
  const submit = h("button", { type: "submit", class: "btn primary big" }, "Create the admin");
  const form = h("form", { class: "card narrow", "aria-labelledby": "setup-title" },
    h("h1", { id: "setup-title" }, "First start"),
    h("p", {}, "This service has no user yet. Create the first administrator: they add the " +
      "other users (caregivers, supervisors) afterwards."),
    field("Admin name", name, "letters, digits or . _ - @"),
    field("Password", password, "at least 10 characters, not the name"),
    field("Password again", again),
    submit, msg.el);
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    msg.clear();
    if (password.value !== again.value) {
      msg.error("The two passwords differ.");
      again.select();
      return;
    }
    submit.disabled = true;
    post<{ csrf_token: string }>("/setup", { name: name.value.trim(), password: password.value },
      { quiet401: true })
      .then((r) => enter(ctx, r.csrf_token))
      .catch((e: ApiError) => {
        if (e.status === 409) {
          msg.error("This service is already set up: sign in instead.");
          window.setTimeout(() => ctx.go("login"), 1500);
        } else msg.error(e.message);
      })
      .finally(() => { submit.disabled = false; });
  });
  root.append(h("div", { class: "center" }, form));
  name.focus();
};
