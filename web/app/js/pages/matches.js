// Live and recent matches: a table that refreshes itself every few seconds.

import { api } from '../api.js';
import { h, num, replaceRows, showError, when } from '../dom.js';

const REFRESH_MS = 3000;

export function seatName(seat) {
  if (!seat) return '–';
  return seat.kind === 'policy' ? seat.policy || seat.policy_id : 'remote';
}

function row(m) {
  const sc = m.score || {};
  return h(
    'tr',
    { dataset: { match: m.id } },
    h('td', {}, h('a', { href: `#/matches/${encodeURIComponent(m.id)}` }, m.id)),
    h('td', {}, m.game_name),
    h('td', {}, h('span', { class: `status status-${m.status}` }, m.status)),
    h('td', { class: 'num' }, m.episode),
    h('td', { class: 'num' }, m.step),
    h('td', {}, seatName(m.seats && m.seats.invader)),
    h('td', {}, seatName(m.seats && m.seats.defender)),
    h('td', { class: 'num' }, `${sc.episodes ?? 0} (${sc.captures ?? 0} / ${sc.invasions ?? 0})`),
    h('td', { class: 'num' }, num(sc.mean_distance)),
    h('td', {}, when(m.updated_at_ms)),
  );
}

export async function render(root, _params, _query, ctx) {
  document.title = 'Matches · territory';
  const body = h('tbody');
  const summary = h('p', { class: 'muted', 'aria-live': 'polite' });
  const refresh = h('button', { type: 'button', onclick: () => load() }, 'Refresh');
  root.append(
    h('h1', {}, 'Matches'),
    h('p', {}, 'Live matches first, then recent ones. Open a match to watch it move by move or replay its episodes. ', h('a', { href: '#/play' }, 'Play one yourself'), '.'),
    h('div', { class: 'toolbar' }, refresh, summary),
    h('div', { class: 'table-wrap' },
      h('table', { class: 'data', id: 'matches-table' },
        h('caption', { class: 'sr-only' }, 'Matches'),
        h('thead', {}, h('tr', {},
          ['Match', 'Game', 'Status', 'Episode', 'Step', 'Invader', 'Defender', 'Episodes (captures / invasions)', 'Mean distance', 'Updated']
            .map((t) => h('th', { scope: 'col' }, t)))),
        body)),
  );
  let failed = false;
  async function load() {
    try {
      const { matches } = await api('/v1/matches?limit=100', { signal: ctx.signal });
      const open = matches.filter((m) => m.status === 'open').length;
      replaceRows(body, (matches.length ? matches.map(row) : [h('tr', {}, h('td', { colspan: 10 }, 'No matches yet.'))]));
      summary.textContent = `${matches.length} matches, ${open} live.`;
      failed = false;
    } catch (e) {
      if (e.name === 'AbortError') return;
      if (!failed) showError(e, 'Loading the matches');
      failed = true;
    }
  }
  await load();
  const timer = setInterval(load, REFRESH_MS);
  ctx.onCleanup(() => clearInterval(timer));
}
