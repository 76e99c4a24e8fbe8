// Tournaments: a form that starts a round robin between policies, and the list.

import { api, rememberOwner } from '../api.js';
import { field, h, replaceRows, select, showError, when } from '../dom.js';

const REFRESH_MS = 3000;
/** Reference policies every preset has, for both roles (`{preset}/{role}/{name}`). */
const REFERENCE = ['nash', 'random', 'minimax-q', 'wolf-phc', 'q-learning'];
const DEFAULT_ON = ['nash', 'random', 'minimax-q'];
const LEARNERS = ['minimax-q', 'wolf-phc', 'phc', 'q-learning'];

function row(t) {
  const p = t.progress || { done: 0, total: 0 };
  const best = (list) => (list && list.length && list[0].episodes ? list[0].name : '–');
  return h('tr', { dataset: { tournament: t.id } },
    h('td', {}, h('a', { href: `#/tournaments/${encodeURIComponent(t.id)}` }, t.id)),
    h('td', {}, t.game_name),
    h('td', {}, h('span', { class: `status status-${t.status}` }, t.status)),
    h('td', { class: 'num' }, `${p.done} / ${p.total}`),
    h('td', {}, (t.entrants || []).map((e) => e.name).join(', ')),
    h('td', {}, best(t.standings && t.standings.defender)),
    h('td', {}, best(t.standings && t.standings.invader)),
    h('td', { class: 'num' }, String(t.episodes)),
    h('td', {}, when(t.created_at_ms)));
}

export async function render(root, _params, _query, ctx) {
  document.title = 'Tournaments · territory';
  root.append(h('h1', {}, 'Tournaments'));

  let presets = [];
  let policies = [];
  try {
    [{ presets }, { policies }] = await Promise.all([api('/v1/presets', { signal: ctx.signal }), api('/v1/policies', { signal: ctx.signal })]);
  } catch (e) {
    if (e.name !== 'AbortError') showError(e, 'Loading the presets and policies');
  }

  const preset = select({ id: 'tour-preset' }, presets.map((p) => [p.name, p.name]), 'paper-6x6');
  const episodes = h('input', { type: 'number', id: 'tour-episodes', min: 1, step: 1, value: 50, required: true, inputmode: 'numeric' });
  const seed = h('input', { type: 'number', id: 'tour-seed', min: 0, step: 1, value: 1, required: true, inputmode: 'numeric' });
  const checks = REFERENCE.map((name) => h('input', { type: 'checkbox', value: name, id: `tour-entrant-${name}`, checked: DEFAULT_ON.includes(name) }));
  // One more entrant made of any two stored policies (e.g. trained ones).
  const extraName = h('input', { type: 'text', id: 'tour-extra-name', placeholder: 'e.g. mine', autocomplete: 'off' });
  const extraDefender = h('select', { id: 'tour-extra-defender' });
  const extraInvader = h('select', { id: 'tour-extra-invader' });
  function fillExtra() {
    const opts = (role) => [h('option', { value: '' }, '(none)'),
      ...policies.filter((p) => p.game === preset.value && p.role === role).map((p) => h('option', { value: p.name }, p.name))];
    extraDefender.replaceChildren(...opts('defender'));
    extraInvader.replaceChildren(...opts('invader'));
  }
  fillExtra();
  preset.addEventListener('change', fillExtra);
  // Or a learner, trained in both roles before play.
  const learnerName = h('input', { type: 'text', id: 'tour-learner-name', placeholder: 'e.g. wolf', autocomplete: 'off' });
  const learnerAlgo = select({ id: 'tour-learner-algorithm' }, [['', '(none)'], ...LEARNERS.map((a) => [a, a])], '');
  const learnerIterations = h('input', { type: 'number', id: 'tour-learner-iterations', min: 1, step: 1, placeholder: '200000', inputmode: 'numeric' });
  const submit = h('button', { type: 'submit', id: 'tour-start' }, 'Start tournament');
  const form = h('form', { class: 'panel', id: 'tournament-form', 'aria-labelledby': 'tour-h' },
    h('h2', { id: 'tour-h' }, 'Start a tournament'),
    h('p', { class: 'muted' }, 'Every entrant defends against every other entrant\u2019s invader, for the given number of episodes a pairing.'),
    h('div', { class: 'form-grid' },
      field('Game', preset),
      field('Episodes per pairing', episodes),
      field('Seed', seed)),
    h('fieldset', {}, h('legend', {}, 'Reference entrants (both roles)'),
      h('div', { class: 'checks' }, checks.map((c) => h('label', {}, c, c.value)))),
    h('fieldset', {}, h('legend', {}, 'An entrant of two stored policies (optional)'),
      h('div', { class: 'form-grid' },
        field('Name', extraName),
        field('Defender policy', extraDefender),
        field('Invader policy', extraInvader))),
    h('fieldset', {}, h('legend', {}, 'A learner entrant (optional; trained by self-play first)'),
      h('div', { class: 'form-grid' },
        field('Name', learnerName),
        field('Algorithm', learnerAlgo),
        field('Training iterations', learnerIterations))),
    h('div', { class: 'form-actions' }, submit));
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    const entrants = checks.filter((c) => c.checked).map((c) => ({ name: c.value, policy: c.value }));
    if (extraName.value.trim() || extraDefender.value || extraInvader.value) {
      const e = { name: extraName.value.trim() || 'custom' };
      if (extraDefender.value) e.defender = extraDefender.value;
      if (extraInvader.value) e.invader = extraInvader.value;
      entrants.push(e);
    }
    if (learnerAlgo.value) {
      const learner = { algorithm: learnerAlgo.value };
      if (learnerIterations.value) learner.iterations = Number(learnerIterations.value);
      entrants.push({ name: learnerName.value.trim() || `${learnerAlgo.value}-learner`, learner });
    }
    const body = { preset: preset.value, episodes: Number(episodes.value), seed: Number(seed.value), entrants };
    submit.disabled = true;
    try {
      const t = await api('/v1/tournaments', { body });
      // Its owner token cancels it: kept for the tournament's page.
      rememberOwner('tournament', t.id, t.owner_token);
      location.hash = `#/tournaments/${encodeURIComponent(t.id)}`;
    } catch (e) {
      showError(e, 'Starting the tournament');
    } finally {
      submit.disabled = false;
    }
  });

  const body = h('tbody');
  root.append(form,
    h('section', { 'aria-labelledby': 'tours-h' },
      h('h2', { id: 'tours-h' }, 'All tournaments'),
      h('div', { class: 'table-wrap' },
        h('table', { class: 'data', id: 'tournaments-table' },
          h('thead', {}, h('tr', {}, ['Tournament', 'Game', 'Status', 'Progress', 'Entrants', 'Best defender', 'Best invader', 'Episodes', 'Created'].map((t) => h('th', { scope: 'col' }, t)))),
          body))));
  let failed = false;
  async function load() {
    try {
      const { tournaments } = await api('/v1/tournaments', { signal: ctx.signal });
      const rows = tournaments.slice().sort((a, b) => b.created_at_ms - a.created_at_ms).map(row);
      replaceRows(body, (rows.length ? rows : [h('tr', {}, h('td', { colspan: 9 }, 'No tournaments yet.'))]));
      failed = false;
    } catch (e) {
      if (e.name === 'AbortError') return;
      if (!failed) showError(e, 'Loading the tournaments');
      failed = true;
    }
  }
  await load();
  const timer = setInterval(load, REFRESH_MS);
  ctx.onCleanup(() => clearInterval(timer));
}

