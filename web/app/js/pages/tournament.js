// One tournament: standings per role with the exploitability beside the score, ratings
// with their uncertainty, the pairwise matrix as a heat map, live while it runs; its
// creator's browser (which kept the owner token) may cancel it.

import { api, follow, ownerToken, seg } from '../api.js';
import { ticks } from '../chart.js';
import { h, num, pct, s, showError, when } from '../dom.js';

const FINAL = ['finished', 'cancelled', 'failed'];
const Z95 = 1.96;

function ci(st) {
  return st.ci95 ? `[${num(st.ci95[0])}, ${num(st.ci95[1])}]` : '';
}

// Why a table's order and its ratings may disagree (the command line's tournament
// prints the same note above its tables).
const RATING_NOTE = 'Rows are ordered by mean distance; the rating (Bradley-Terry) counts wins against the Nash line, '
  + 'not distances, so the two orders may differ: a defender wins an episode that ends farther out than '
  + 'the mean distance of exact Nash play, the invader an episode that ends nearer, and a tie counts half to each.';
const RATING_TITLE = 'Bradley-Terry rating in logits on wins against the Nash line (an episode is a defender\u2019s win '
  + 'when it ends farther out than exact Nash play\u2019s mean distance), not on mean distance, so its order may differ from the rows\u2019.';

function standingsTable(role, rows) {
  const better = role === 'defender' ? 'higher' : 'lower';
  return h('div', { class: 'table-wrap' },
    h('table', { class: 'data standings', id: `standings-${role}`, 'aria-describedby': `standings-${role}-note` },
      h('caption', { class: 'sr-only' }, `${role} standings, best first (${better} mean distance is better)`),
      h('thead', {}, h('tr', {},
        h('th', { scope: 'col', class: 'num' }, '#'),
        h('th', { scope: 'col' }, 'Entrant'),
        h('th', { scope: 'col', class: 'num' }, 'Episodes'),
        h('th', { scope: 'col', class: 'num' }, 'Mean distance'),
        h('th', { scope: 'col', class: 'num' }, '95% CI'),
        h('th', { scope: 'col', class: 'num' }, 'Exploitability'),
        h('th', { scope: 'col', class: 'num', title: RATING_TITLE }, 'Rating ± SE'),
        h('th', { scope: 'col', class: 'num' }, 'Capture'),
        h('th', { scope: 'col', class: 'num' }, 'Invasion'),
        h('th', { scope: 'col', class: 'num' }, 'Step cap'),
        h('th', { scope: 'col', class: 'num' }, 'Timeouts'),
        h('th', { scope: 'col', class: 'num' }, 'Forfeits'))),
      h('tbody', {}, rows.map((st, i) => h('tr', { dataset: { entrant: st.name } },
        h('td', { class: 'num' }, String(i + 1)),
        h('th', { scope: 'row' }, st.name),
        h('td', { class: 'num' }, String(st.episodes)),
        h('td', { class: 'num' }, num(st.mean_distance)),
        h('td', { class: 'num' }, ci(st)),
        h('td', { class: 'num exploit' }, num(st.exploitability, 3)),
        h('td', { class: 'num' }, st.rating === null || st.rating === undefined ? '–' : `${num(st.rating)} ± ${num(st.rating_se)}`),
        h('td', { class: 'num' }, pct(st.capture_rate)),
        h('td', { class: 'num' }, pct(st.invasion_rate)),
        h('td', { class: 'num' }, pct(st.truncation_rate)),
        h('td', { class: 'num' }, String(st.timeouts ?? 0)),
        h('td', { class: 'num' }, String(st.forfeits ?? 0)))))));
}

/** Ratings with 95% intervals (rating ± 1.96 SE), one row per entrant. */
function ratingPlot(role, rows) {
  const rated = rows.filter((r) => r.rating !== null && r.rating !== undefined);
  if (!rated.length) return h('p', { class: 'muted' }, 'No ratings yet.');
  const lo = Math.min(...rated.map((r) => r.rating - Z95 * (r.rating_se || 0)));
  const hi = Math.max(...rated.map((r) => r.rating + Z95 * (r.rating_se || 0)));
  const a = lo === hi ? lo - 1 : lo;
  const b = lo === hi ? hi + 1 : hi;
  const W = 420;
  const rowH = 20;
  const left = 96;
  const right = 56;
  const H = rated.length * rowH + 26;
  const x = (v) => left + ((v - a) / (b - a)) * (W - left - right);
  const svg = s('svg', {
    class: 'intervals', viewBox: `0 0 ${W} ${H}`, role: 'img', id: `ratings-${role}`,
    'aria-label': `${role} ratings with 95% intervals: ${rated.map((r) => `${r.name} ${num(r.rating)} ± ${num(Z95 * (r.rating_se || 0))}`).join('; ')}`,
  });
  for (const t of ticks(a, b, 4)) {
    svg.append(s('line', { class: 'axis', x1: x(t), x2: x(t), y1: 4, y2: H - 18, 'stroke-dasharray': '2 3' }),
      s('text', { x: x(t), y: H - 6, 'text-anchor': 'middle' }, String(t)));
  }
  rated.forEach((r, i) => {
    const y = 12 + i * rowH;
    const se = Z95 * (r.rating_se || 0);
    svg.append(
      s('text', { x: left - 6, y: y + 3, 'text-anchor': 'end' }, r.name),
      s('line', { class: 'whisker', x1: x(r.rating - se), x2: x(r.rating + se), y1: y, y2: y }),
      s('circle', { class: 'dot', cx: x(r.rating), cy: y, r: 3.5 }),
      s('text', { x: W - right + 6, y: y + 3 }, num(r.rating)),
    );
  });
  return svg;
}

/** A colour from light (low distance: good for the invader) to dark blue (high: good for the defender). */
function heatRgb(t) {
  const lo = [255, 244, 214];
  const hiC = [31, 95, 168];
  return lo.map((v, i) => Math.round(v + (hiC[i] - v) * t));
}

function heat(t) {
  return `rgb(${heatRgb(t).join(',')})`;
}

/** The text colour (near-black or white) with the higher contrast on the cell's colour. */
function ink(t) {
  const lin = (v) => {
    const c = v / 255;
    return c <= 0.03928 ? c / 12.92 : ((c + 0.055) / 1.055) ** 2.4;
  };
  const [r, g, b] = heatRgb(t).map(lin);
  const lum = 0.2126 * r + 0.7152 * g + 0.0722 * b;
  const dark = 0.0144; // #1d1f21
  return (lum + 0.05) / (dark + 0.05) >= 1.05 / (lum + 0.05) ? '#1d1f21' : '#fff';
}

function heatMap(pw, nash) {
  const vals = pw.mean_distance.flat().filter((v) => v !== null && v !== undefined);
  if (!pw.entrants.length) return h('p', { class: 'muted' }, 'No entrants.');
  const lo = vals.length ? Math.min(...vals) : 0;
  const hi = vals.length ? Math.max(...vals) : 1;
  const t = (v) => (hi > lo ? (v - lo) / (hi - lo) : 0.5);
  const table = h('table', { class: 'data heat', id: 'pairwise' },
    h('caption', { class: 'sr-only' }, 'Mean terminal distance by pairing: rows defend, columns invade'),
    h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Defender \\ Invader'), pw.entrants.map((n) => h('th', { scope: 'col' }, n)))),
    h('tbody', {}, pw.entrants.map((d, i) => h('tr', {},
      h('th', { scope: 'row' }, d),
      pw.entrants.map((inv, j) => {
        const v = (pw.mean_distance[i] || [])[j];
        if (v === null || v === undefined) {
          return h('td', { class: `heat-cell${i === j ? ' diag' : ''}`, 'aria-label': i === j ? 'not played (same entrant)' : 'not played yet' }, '–');
        }
        const k = t(v);
        return h('td', {
          class: 'heat-cell',
          style: `background:${heat(k)};color:${ink(k)}`,
          title: `${d} defending against ${inv}: mean distance ${num(v)}`,
        }, num(v));
      })))));
  const legend = h('div', { class: 'heat-legend' },
    h('span', {}, `${num(lo)} (invader better)`),
    h('span', { class: 'bar', style: `background:linear-gradient(to right, ${heat(0)}, ${heat(1)})`, 'aria-hidden': 'true' }),
    h('span', {}, `${num(hi)} (defender better)`),
    nash !== null && nash !== undefined ? h('span', { class: 'muted' }, ` · Nash play: ${num(nash)}`) : null);
  return h('div', {}, h('div', { class: 'table-wrap' }, table), legend);
}

function entrantsTable(entrants, names) {
  const policy = (id) => (id ? h('a', { href: `#/policies?name=${encodeURIComponent(names.get(id) || id)}` }, names.get(id) || id) : '–');
  const kind = (e) => {
    if (e.kind === 'learner' && e.learner) return `learner (${e.learner.algorithm})`;
    if (e.kind === 'remote') return `remote${e.connected === true ? ', connected' : e.connected === false ? ', not connected' : ''}`;
    return e.kind;
  };
  return h('div', { class: 'table-wrap' },
    h('table', { class: 'data', id: 'entrants' },
      h('thead', {}, h('tr', {}, ['Entrant', 'Kind', 'Defender policy', 'Invader policy', 'Exploitability (defender)', 'Exploitability (invader)'].map((x) => h('th', { scope: 'col' }, x)))),
      h('tbody', {}, entrants.map((e) => h('tr', {},
        h('th', { scope: 'row' }, e.name),
        h('td', {}, kind(e)),
        h('td', {}, policy(e.defender)),
        h('td', {}, policy(e.invader)),
        h('td', { class: 'num' }, num(e.exploitability && e.exploitability.defender, 3)),
        h('td', { class: 'num' }, num(e.exploitability && e.exploitability.invader, 3)))))));
}

export async function render(root, [id], _query, ctx) {
  document.title = `Tournament ${id} · territory`;
  root.append(h('h1', {}, `Tournament ${id}`));
  let view;
  try {
    view = await api(`/v1/tournaments/${seg(id)}`, { signal: ctx.signal });
  } catch (e) {
    if (e.name !== 'AbortError') {
      showError(e, `Loading tournament ${id}`);
      root.append(h('p', {}, h('a', { href: '#/tournaments' }, 'Back to the tournaments')));
    }
    return;
  }
  // Entrants name their policies by id; the page shows names.
  const names = new Map();
  try {
    const { policies } = await api('/v1/policies', { signal: ctx.signal });
    for (const p of policies) names.set(p.id, p.name);
  } catch (e) {
    if (e.name === 'AbortError') return;
    showError(e, 'Loading the policy names');
  }

  const status = h('span', { id: 'tournament-status' });
  const nash = h('span', { id: 'tournament-nash' });
  const progress = h('progress', { id: 'tournament-progress', 'aria-label': 'Tournament progress' });
  const progressText = h('span', { id: 'tournament-done' });
  const playing = h('p', { id: 'tournament-playing', class: 'muted', 'aria-live': 'polite' });
  const liveNote = h('span', { class: 'muted' });
  // Only its owner (the owner token its creation returned, kept by the browser that
  // created it) or the operator may cancel it.
  const token = ownerToken('tournament', id);
  const cancel = h('button', {
    type: 'button',
    class: 'secondary',
    id: 'tournament-cancel',
    disabled: !token,
    'aria-describedby': token ? null : 'tournament-cancel-note',
  }, 'Cancel the tournament');
  const cancelNote = token
    ? null
    : h('span', { class: 'muted', id: 'tournament-cancel-note' },
      'Only its creator (the browser that started it) or the server\u2019s operator may cancel this tournament.');
  const cancelRow = h('div', { class: 'form-actions' }, cancel, cancelNote);
  const standings = h('div', { id: 'standings' });
  const ratings = h('div', { class: 'split', id: 'ratings' });
  const pairwise = h('section', { class: 'panel', 'aria-labelledby': 'pw-h' });
  const entrants = h('section', { class: 'panel', 'aria-labelledby': 'ent-h' });
  root.append(
    h('section', { class: 'panel' },
      h('dl', { class: 'facts' },
        h('dt', {}, 'Status'), h('dd', {}, status, ' ', liveNote),
        h('dt', {}, 'Game'), h('dd', {}, view.game_name),
        h('dt', {}, 'Episodes a pairing'), h('dd', {}, String(view.episodes)),
        h('dt', {}, 'Seed'), h('dd', {}, String(view.seed)),
        h('dt', {}, 'Nash distance'), h('dd', {}, nash),
        h('dt', {}, 'Progress'), h('dd', {}, progress, ' ', progressText),
        h('dt', {}, 'Created'), h('dd', {}, when(view.created_at_ms))),
      playing,
      cancelRow),
    standings, ratings, pairwise, entrants);

  // The live stream, once followed; closed when the page shows a final state.
  let stop = null;
  function endLive() {
    if (stop) stop();
    liveNote.textContent = '';
  }

  cancel.addEventListener('click', async () => {
    if (!token) return;
    cancel.disabled = true;
    try {
      // Answered at once: cancelling until its work has stopped; the live events then
      // show it cancelled.
      const v = await api(`/v1/tournaments/${seg(id)}/cancel`, { method: 'POST', token });
      show(v);
      if (FINAL.includes(v.status)) endLive();
    } catch (e) {
      showError(e, 'Cancelling the tournament');
      cancel.disabled = false;
    }
  });

  let shown = null;
  function show(v) {
    if (!v || !v.standings) return;
    // A reply or an event older than what is shown does not undo a final state, nor
    // the cancelling a cancel's reply showed.
    if (shown && FINAL.includes(shown) && !FINAL.includes(v.status)) return;
    if (shown === 'cancelling' && !FINAL.includes(v.status) && v.status !== 'cancelling') return;
    shown = v.status;
    status.textContent = v.status === 'pending'
      ? 'pending (training learners, computing exploitability)'
      : v.status === 'cancelling' ? 'cancelling (its work is stopping)' : v.status;
    if (v.error) status.textContent += `: ${v.error}`;
    status.className = `status status-${v.status}`;
    status.dataset.status = v.status;
    nash.textContent = v.nash_distance === null || v.nash_distance === undefined
      ? '–'
      : `${num(v.nash_distance)} (mean terminal distance of exact Nash play from the start; in the ratings a defender wins an episode that ends farther out)`;
    const p = v.progress || { done: 0, total: 0 };
    progress.max = Math.max(1, p.total);
    progress.value = p.done;
    progressText.textContent = `${p.done} of ${p.total} played`;
    cancelRow.hidden = FINAL.includes(v.status) || v.status === 'cancelling';
    if (FINAL.includes(v.status)) playing.textContent = '';
    const st = v.standings;
    standings.replaceChildren(...['defender', 'invader'].map((role) => h('section', { class: 'panel', 'aria-labelledby': `st-${role}-h` },
      h('h2', { id: `st-${role}-h` }, role === 'defender' ? 'Defenders' : 'Invaders'),
      h('p', { class: 'muted' }, role === 'defender' ? 'Best first: the higher the mean terminal distance, the better.' : 'Best first: the lower the mean terminal distance, the better.'),
      h('p', { class: 'muted', id: `standings-${role}-note` }, RATING_NOTE),
      standingsTable(role, st[role] || []))));
    ratings.replaceChildren(...['defender', 'invader'].map((role) => h('section', { class: 'panel', 'aria-labelledby': `rt-${role}-h` },
      h('h2', { id: `rt-${role}-h` }, `${role === 'defender' ? 'Defender' : 'Invader'} ratings`),
      h('p', { class: 'muted' }, 'Bradley-Terry ratings in logits (higher is better in each role), with 95% intervals.'),
      ratingPlot(role, st[role] || []))));
    const pw = v.pairwise || st.pairwise;
    pairwise.replaceChildren(h('h2', { id: 'pw-h' }, 'Pairwise mean distance'),
      h('p', { class: 'muted' }, 'Rows defend, columns invade.'),
      pw ? heatMap(pw, v.nash_distance) : h('p', { class: 'muted' }, 'Not available.'));
    entrants.replaceChildren(h('h2', { id: 'ent-h' }, 'Entrants'), entrantsTable(v.entrants || [], names));
  }

  show(view);
  if (FINAL.includes(view.status)) return;
  liveNote.textContent = '(live)';
  stop = follow(`/v1/tournaments/${seg(id)}/events`, {
    tournament: (v) => {
      show(v);
      if (FINAL.includes(v.status)) {
        liveNote.textContent = '';
        return true;
      }
      return false;
    },
    match_started: (m) => {
      playing.replaceChildren('Now playing: ', `${m.defender} defending against ${m.invader}`,
        m.match_id ? h('span', {}, ' (', h('a', { href: `#/matches/${encodeURIComponent(m.match_id)}` }, m.match_id), ')') : '');
    },
    match_finished: (m) => {
      const r = m.result;
      const mean = r && r.episodes ? ` mean distance ${num(r.distances.reduce((acc, n, d) => acc + n * d, 0) / r.episodes)}` : '';
      playing.replaceChildren(`Finished: ${m.defender} defending against ${m.invader}${mean ? ',' : ''}${mean}`,
        m.match_id ? h('span', {}, ' (', h('a', { href: `#/matches/${encodeURIComponent(m.match_id)}` }, m.match_id), ')') : '', '.');
    },
  }, (e) => {
    liveNote.textContent = '(not live)';
    showError(e);
  });
  ctx.onCleanup(stop);
}
