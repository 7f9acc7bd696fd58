// The daemon's operator API (docs/api.md) from the page: the bearer token kept in
// sessionStorage, errors as ApiError (status, code, message, path), and the server-sent
// events of GET /events read through fetch (EventSource cannot send the token).

const TOKEN_KEY = 'flightd-token';

export function token() {
  return sessionStorage.getItem(TOKEN_KEY);
}

export function setToken(t) {
  if (t) sessionStorage.setItem(TOKEN_KEY, t);
  else sessionStorage.removeItem(TOKEN_KEY);
}

/** An error answer of the API: HTTP status, short code, message, JSON path (if any). */
export class ApiError extends Error {
  constructor(status, body) {
    super(body && body.message ? body.message : `HTTP ${status}`);
    this.status = status;
    this.code = (body && body.error) || 'http';
    this.path = (body && body.path) || null;
    this.body = body;
  }
}

/** Called when the API answers 401: the page asks for the token again. */
let onUnauthorized = () => {};
export function whenUnauthorized(f) {
  onUnauthorized = f;
}

/**
 * Calls the API. `body` is sent as is (a string or a Blob) or as JSON (an object).
 * Resolves to the parsed JSON (or the Response with `raw`), rejects with ApiError.
 */
export async function api(method, path, body, { raw = false } = {}) {
  const headers = { Authorization: `Bearer ${token() || ''}` };
  let payload = body;
  if (body !== undefined && body !== null && typeof body === 'object' && !(body instanceof Blob)) {
    payload = JSON.stringify(body);
    headers['Content-Type'] = 'application/json';
  }
  const r = await fetch(path, { method, headers, body: payload });
  if (r.status === 401) onUnauthorized();
  if (!r.ok && !(r.status === 409 && raw === 'conflict')) {
    let b = null;
    try {
      b = await r.json();
    } catch {
      b = { error: 'http', message: `HTTP ${r.status} ${r.statusText}` };
    }
    throw new ApiError(r.status, b);
  }
  if (raw === true) return r;
  return { status: r.status, ...(await r.json()) };
}

/**
 * Follows GET /events: calls `handlers[event](data)` for each event (`job`, `flight`,
 * `status`, `lagged`), reconnecting after a break (1 s, then up to 10 s). Returns a
 * function that stops it.
 */
export function followEvents(handlers, onState = () => {}) {
  let stopped = false;
  let controller = null;
  let delay = 1000;
  const run = async () => {
    while (!stopped) {
      controller = new AbortController();
      try {
        const r = await fetch('/events', {
          headers: { Authorization: `Bearer ${token() || ''}` },
          signal: controller.signal,
        });
        if (r.status === 401) {
          onUnauthorized();
          return;
        }
        if (!r.ok) throw new Error(`events: HTTP ${r.status}`);
        onState(true);
        delay = 1000;
        const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
        let buf = '';
        for (;;) {
          const { value, done } = await reader.read();
          if (done) break;
          buf += value;
          let end;
          while ((end = buf.indexOf('\n\n')) >= 0) {
            const block = buf.slice(0, end);
            buf = buf.slice(end + 2);
            let name = 'message';
            const data = [];
            for (const line of block.split('\n')) {
              if (line.startsWith('event:')) name = line.slice(6).trim();
              else if (line.startsWith('data:')) data.push(line.slice(5).replace(/^ /, ''));
            }
            if (!data.length || !handlers[name]) continue;
            const text = data.join('\n');
            let parsed = text;
            try {
              parsed = JSON.parse(text);
            } catch {
              /* a plain-text event (lagged) */
            }
            handlers[name](parsed);
          }
        }
      } catch (e) {
        if (stopped) return;
      }
      onState(false);
      await new Promise((res) => setTimeout(res, delay));
      delay = Math.min(delay * 2, 10000);
    }
  };
  run();
  return () => {
    stopped = true;
    if (controller) controller.abort();
  };
}
