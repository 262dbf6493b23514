// What every page gets: who is signed in, the live feed, navigation, a way to sign in/out.

import type { Me } from "./api";
import type { LiveFeed } from "./live";

export interface Ctx {
  me: Me | null;
  feed: LiveFeed;
  go(route: string): void;
  signedIn(me: Me, csrf: string | null): void;
}

/** A page draws into `root` and returns what to undo when it is left (timers, listeners). */
export type Page = (root: HTMLElement, ctx: Ctx, arg: string) => (() => void) | void;
