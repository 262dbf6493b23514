// Whether the service is reachable: the API's fetches and the live socket report here, the
// banner listens. Lost when a fetch fails or the socket closes; found again on the next success.

type Listener = (lost: boolean, why: string) => void;

const listeners = new Set<Listener>();
const down = new Map<string, string>(); // source ("http", "live") → why

export function onConnection(fn: Listener): () => void {
  listeners.add(fn);
  fn(down.size > 0, [...down.values()].join("; "));
  return () => listeners.delete(fn);
}

function notify(): void {
  const lost = down.size > 0;
  const why = [...down.values()].join("; ");
  for (const fn of listeners) fn(lost, why);
}

export function reportLost(source: string, why: string): void {
  if (down.get(source) === why) return;
  down.set(source, why);
  notify();
}

export function reportOk(source: string): void {
  if (!down.has(source)) return;
  down.delete(source);
  notify();
}

export function connectionLost(): boolean {
  return down.size > 0;
}
