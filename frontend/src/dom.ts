// A tiny element builder: h("button", {class: "big", onclick: go}, "Raise").

type Child = Node | string | number | null | undefined | false;
type AttrValue = string | number | boolean | null | undefined | ((ev: never) => void);

export function h<K extends keyof HTMLElementTagNameMap>(
  tag: K,
  attrs: Record<string, AttrValue> = {},
  ...children: (Child | Child[])[]
): HTMLElementTagNameMap[K] {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith("on") && typeof v === "function") {
      el.addEventListener(k.slice(2), v as EventListener);
    } else if (k === "class") {
      el.className = String(v);
    } else if (k === "value" && "value" in el) {
      (el as HTMLInputElement).value = String(v);
    } else {
      el.setAttribute(k, v === true ? "" : String(v));
    }
  }
  append(el, children);
  return el;
}

function append(el: Element, children: (Child | Child[])[]): void {
  for (const c of children) {
    if (Array.isArray(c)) append(el, c);
    else if (c === null || c === undefined || c === false) continue;
    else el.append(c instanceof Node ? c : String(c));
  }
}

/** Replace an element's children. */
export function fill(el: Element, ...children: (Child | Child[])[]): void {
  el.replaceChildren();
  append(el, children);
}

const SVG_NS = "http://www.w3.org/2000/svg";

export function svg<K extends keyof SVGElementTagNameMap>(
  tag: K,
  attrs: Record<string, string | number> = {},
  ...children: (SVGElement | string)[]
): SVGElementTagNameMap[K] {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, String(v));
  for (const c of children) el.append(c);
  return el;
}

/** A labelled form field: <label>text <input …></label> with a hint for screen readers. */
export function field(label: string, input: HTMLElement, hint?: string): HTMLLabelElement {
  const lab = h("label", { class: "field" }, h("span", { class: "field-label" }, label), input);
  if (hint) {
    const id = `hint-${Math.random().toString(36).slice(2, 9)}`;
    input.setAttribute("aria-describedby", id);
    lab.append(h("span", { class: "hint", id }, hint));
  }
  return lab;
}

/** A message line (role=status, or role=alert for an error) that can be set and cleared. */
export function messageLine(): { el: HTMLElement; ok(t: string): void; error(t: string): void;
  clear(): void } {
  const el = h("p", { class: "msg", role: "status", "aria-live": "polite" });
  return {
    el,
    ok(t: string) { el.className = "msg ok"; el.setAttribute("role", "status"); el.textContent = t; },
    error(t: string) {
      el.className = "msg err"; el.setAttribute("role", "alert"); el.textContent = t;
    },
    clear() { el.className = "msg"; el.textContent = ""; },
  };
}
