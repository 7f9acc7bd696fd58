// Small DOM helpers shared by the page's modules.

export const $ = (id) => document.getElementById(id);

/** Shows `err` (an ApiError or Error) in the element `id`, with the JSON path the API named. */
export function showError(id, err, prefix = '') {
  const box = $(id);
  box.hidden = false;
  box.textContent = '';
  const msg = document.createElement('div');
  msg.className = 'message';
  msg.textContent = `${prefix}${err.message}`;
  box.appendChild(msg);
  if (err.path) {
    const p = document.createElement('div');
    p.className = 'field';
    p.innerHTML = 'field: <code></code>';
    p.querySelector('code').textContent = err.path;
    box.appendChild(p);
  }
  if (err.code) box.dataset.code = err.code;
}

export function clearError(id) {
  const box = $(id);
  box.hidden = true;
  box.textContent = '';
  delete box.dataset.code;
}

export function fmt(x, digits = 2) {
  return Number.isFinite(x) ? x.toFixed(digits) : '—';
}
