// Small DOM helpers: element builders for HTML and SVG, number formatting, and the
// page's error banner.

const SVG_NS = 'http://www.w3.org/2000/svg';

function build(el, attrs, children) {
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith('on') && typeof v === 'function') {
      el.addEventListener(k.slice(2), v);
    } else if (k === 'text') {
      el.textContent = v;
    } else if (k === 'dataset') {
      Object.assign(el.dataset, v);
    } else if (k === 'value' && 'value' in el) {
      el.value = v;
    } else {
      el.setAttribute(k, v === true ? '' : String(v));
    }
  }
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

/** An HTML element: `h('a', {href: '#/x'}, 'text', child)`. */
export function h(tag, attrs, ...children) {
  return build(document.createElement(tag), attrs, children);
}

/** An SVG element. */
export function s(tag, attrs, ...children) {
  return build(document.createElementNS(SVG_NS, tag), attrs, children);
}

/** A number with `digits` decimals, or an en dash when there is none. */
export function num(x, digits = 2) {
  if (x === null || x === undefined || Number.isNaN(x)) return '–';
  return Number(x).toFixed(digits);
}

/** A fraction as a percentage. */
export function pct(x) {
  if (x === null || x === undefined) return '–';
  return `${(100 * x).toFixed(0)}%`;
}

/** A Unix-millisecond time, local. */
export function when(ms) {
  if (!ms) return '–';
  return new Date(ms).toLocaleString();
}

const errors = () => document.getElementById('errors');

/** Shows an error (an ApiError or any Error) in the page's banner. */
export function showError(err, context) {
  const box = errors();
  if (!box) return;
  const text = err && typeof err.describe === 'function' ? err.describe() : String((err && err.message) || err);
  const line = h(
    'div',
    { class: 'error' },
    h('span', { class: 'error-text' }, context ? `${context}: ${text}` : text),
    h('button', { type: 'button', class: 'dismiss', 'aria-label': 'Dismiss this message', onclick: () => line.remove() }, '×'),
  );
  box.append(line);
}

/** Empties the error banner (a new page starts clean). */
export function clearErrors() {
  const box = errors();
  if (box) box.replaceChildren();
}

/** A labelled form field: `<label>text <control></label>` with the control's id. */
export function field(label, control, hint) {
  return h('label', { class: 'field' }, h('span', { class: 'field-label' }, label), control, hint ? h('small', {}, hint) : null);
}

/** A `<select>` from `[value, text]` pairs. */
export function select(attrs, options, selected) {
  return h(
    'select',
    attrs,
    options.map(([value, text]) => h('option', { value, selected: value === selected }, text)),
  );
}

/**
 * Replaces the rows of `tbody`, keeping the keyboard focus on the same row's link when it
 * was there (lists that refresh themselves must not throw the focus away).
 */
export function replaceRows(tbody, rows) {
  const active = document.activeElement;
  const row = active && tbody.contains(active) ? active.closest('tr') : null;
  const key = row ? JSON.stringify(row.dataset) : null;
  tbody.replaceChildren(...rows);
  if (key) {
    const again = [...tbody.rows].find((r) => JSON.stringify(r.dataset) === key);
    const link = again && again.querySelector('a, button');
    if (link) link.focus();
  }
}
