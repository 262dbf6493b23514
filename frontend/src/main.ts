// The app shell: header with the pages, the E-STOP (always visible, one tap, no confirmation),
// the connection banner, the training banner (while the simulator runs a training scenario),
// and a hash router (#/live, #/patients, #/history, #/training, #/settings).

import "./style.css";
import { ApiError, get, idemKey, post, setCsrf, whenSignedOut, type Me, type ShieldState } from "./api";
import type { Ctx, Page } from "./app";
import { onConnection } from "./conn";
import { fill, h } from "./dom";
import { atLeast, stateWords, type Role } from "./format";
import { feed } from "./live";
import { historyPage } from "./pages/history";
import { livePage } from "./pages/live";
import { loginPage, setupPage } from "./pages/login";
import { patientsPage } from "./pages/patients";
import { settingsPage } from "./pages/settings";
import { trainingPage } from "./pages/training";
import { bannerText, firedWords, type TrainingInfo } from "./training";

const PAGES: Record<string, { title: string; page: Page; nav?: boolean; open?: boolean;
  minRole?: Role }> = {
  live: { title: "Live", page: livePage, nav: true },
  patients: { title: "Patients", page: patientsPage, nav: true },
  history: { title: "History", page: historyPage, nav: true },
  training: { title: "Training", page: trainingPage, nav: true, minRole: "caregiver" },
  settings: { title: "Settings", page: settingsPage, nav: true },
  login: { title: "Sign in", page: loginPage, open: true },
  setup: { title: "First start", page: setupPage, open: true },
};

const app = document.getElementById("app") as HTMLElement;
const banner = h("div", { id: "conn-banner", class: "banner", role: "alert", hidden: true });
const nav = h("nav", { class: "pages", "aria-label": "Pages" });
const statePill = h("span", { class: "state-pill", id: "state-pill", "aria-live": "polite" });
const who = h("div", { class: "who" });
const estopMsg = h("div", { class: "estop-msg", id: "estop-msg", role: "alert" });
const estopBtn = h("button", {
  class: "estop", id: "estop", type: "button",
  "aria-label": "Emergency stop: stops the shield at once",
  title: "Emergency stop: one tap stops the shield at once",
}, "E-STOP");
const main = h("main", { id: "main", tabindex: "-1" });
// while state.training is set: on every page, what runs (scenario, virtual patient, speed)
const trainText = h("strong", { id: "training-banner-text" });
const trainFired = h("span", { id: "training-banner-fired" });
const trainBanner = h("div", { id: "training-banner", class: "training-banner", role: "status",
  hidden: true },
  trainText, trainFired,
  h("span", { class: "training-links" },
    h("a", { href: "#/training" }, "Training"), h("a", { href: "#/training/debrief" }, "Debrief")));

app.append(
  h("a", { class: "skip", href: "#main" }, "Skip to the page"),
  banner,
  h("header", { class: "top" },
    h("div", { class: "top-left" },
      h("div", { class: "top-row" }, h("div", { class: "brand" }, "ShieldCare"), nav),
      h("div", { class: "top-row" }, statePill, who)),
    estopBtn),
  trainBanner,
  estopMsg,
  main,
);

let me: Me | null = null;
let leave: (() => void) | void = undefined;
let booted = false;

const ctx: Ctx = {
  get me() { return me; },
  feed,
  go(route: string) {
    if (location.hash === `#/${route}`) render();
    else location.hash = `#/${route}`;
  },
  signedIn(user: Me, csrf: string | null) {
    me = user;
    setCsrf(csrf);
    feed.start();
    drawHeader();
    ctx.go("live");
  },
};

// -- E-STOP --------------------------------------------------------------------------------
let lastEstop = 0;
async function estop(): Promise<void> {
  const now = performance.now();
  if (now - lastEstop < 400) return; // pointerdown and its click: one stop
  lastEstop = now;
  if (!me) {
    estopMsg.textContent = "Sign in to use the E-STOP here — or press the red button on the bed.";
    return;
  }
  estopMsg.textContent = "Emergency stop sent…";
  const key = idemKey("estop");
  for (let attempt = 0; attempt < 3; attempt++) {
    try {
      const s = await post<ShieldState>("/commands/estop", undefined,
        { headers: { "Idempotency-Key": key }, timeoutMs: 3000 });
      feed.setState(s);
      estopMsg.textContent = "Emergency stop: the shield has let go of every keel.";
      return;
    } catch (e) {
      const err = e as ApiError;
      if (err.status !== 0 && err.status !== 503) {
        estopMsg.textContent = `The emergency stop was refused: ${err.message}`;
        return;
      }
    }
  }
  estopMsg.textContent =
    "The emergency stop did not reach the service: press the red button on the bed.";
}
estopBtn.addEventListener("pointerdown", () => void estop());
estopBtn.addEventListener("click", () => void estop());

// -- header ---------------------------------------------------------------------------------
function drawHeader(): void {
  const route = currentRoute();
  const role = me?.role;
  fill(nav, me ? Object.entries(PAGES).filter(([, p]) => p.nav &&
    (!p.minRole || atLeast(role, p.minRole))).map(([name, p]) =>
    h("a", { href: `#/${name}`, class: "nav-link", "aria-current": route === name ? "page" : null },
      p.title)) : []);
  estopBtn.toggleAttribute("aria-disabled", !me);
  estopBtn.classList.toggle("estop-off", !me);
  if (me) {
    const user = me;
    fill(who, h("span", { class: "who-name" }, `${user.name} · ${user.role}`),
      h("button", { type: "button", class: "btn small", onclick: () => void signOut() }, "Sign out"));
  } else {
    fill(who);
    statePill.textContent = "";
    drawTraining(null);
  }
}

let training: TrainingInfo | null = null;
function drawTraining(t: TrainingInfo | null): void {
  training = t;
  trainBanner.hidden = !t;
  document.body.classList.toggle("training", !!t);
  if (t) {
    // only when it changes: the banner is a live region, read out again on every write
    const text = bannerText(t);
    const fired = ` · ${firedWords(t.fired, t.steps)}`;
    if (trainText.textContent !== text) trainText.textContent = text;
    if (trainFired.textContent !== fired) trainFired.textContent = fired;
    trainBanner.dataset.scenario = t.scenario;
    trainBanner.dataset.fired = String(t.fired);
  }
  const page = PAGES[currentRoute()];
  if (page) document.title = `${t ? "Training · " : ""}${page.title} · ShieldCare`;
}

feed.onState((s) => {
  statePill.textContent = me ? stateWords(s.state) : "";
  statePill.dataset.state = s.state;
  document.body.dataset.state = s.state;
  if (s.state !== "estop" && s.state !== "fault") estopMsg.textContent = "";
  drawTraining(me ? s.training ?? null : null);
});

onConnection((lost, why) => {
  banner.hidden = !lost;
  banner.textContent = lost
    ? `Connection to the service lost (${why}). Reconnecting by itself… The bed's own red ` +
      "button stops the shield at any time."
    : "";
  document.body.classList.toggle("offline", lost);
});

async function signOut(): Promise<void> {
  try {
    await post("/auth/logout");
  } catch {
    // signed out on this page either way
  }
  signedOut();
}

function signedOut(): void {
  me = null;
  setCsrf(null);
  feed.stop();
  drawHeader();
  ctx.go("login");
}
whenSignedOut(() => {
  if (me) signedOut();
});

// -- router ---------------------------------------------------------------------------------
function currentRoute(): string {
  const m = location.hash.match(/^#\/([a-z]+)/);
  return m ? m[1] : "live";
}

function render(): void {
  if (!booted) return;
  let route = currentRoute();
  let arg = decodeURIComponent(location.hash.replace(/^#\/[a-z]+\/?/, ""));
  let page = PAGES[route];
  if (!page) route = "live";
  if (!me && !PAGES[route].open) route = "login";
  if (me && PAGES[route].open) route = "live";
  page = PAGES[route];
  if (route !== currentRoute() || !location.hash) {
    arg = "";
    history.replaceState(null, "", `#/${route}`);
  }
  if (leave) leave();
  leave = undefined;
  main.replaceChildren();
  document.title = `${training ? "Training · " : ""}${page.title} · ShieldCare`;
  document.body.dataset.page = route;
  drawHeader();
  leave = page.page(main, ctx, arg);
  if (me) feed.setRate(route === "live" ? 200 : 5, route === "live" ? 20 : 500);
}
window.addEventListener("hashchange", render);

async function boot(): Promise<void> {
  try {
    const s = await get<{ needs_setup: boolean }>("/setup");
    if (s.needs_setup) {
      booted = true;
      history.replaceState(null, "", "#/setup");
      render();
      return;
    }
    try {
      const user = await get<Me>("/auth/me", { quiet401: true });
      me = user;
      setCsrf(user.csrf_token);
      feed.start();
    } catch (e) {
      if ((e as ApiError).status !== 401) throw e;
    }
    booted = true;
    render();
  } catch {
    window.setTimeout(() => void boot(), 2000); // the banner says the service is unreachable
  }
}

void boot();
