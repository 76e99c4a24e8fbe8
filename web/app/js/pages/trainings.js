// Trainings: a form that starts a training job, and the list of jobs.

import { api, rememberOwner } from '../api.js';
import { field, h, num, replaceRows, select, showError, when } from '../dom.js';

const REFRESH_MS = 3000;
export const ALGORITHMS = ['minimax-q', 'wolf-phc', 'phc', 'q-learning', 'random', 'nash', 'fixed-0.8-right'];
const LEARNERS = ALGORITHMS.map((a) => [a, a]);

function row(t) {
  const last = t.curve.length ? t.curve[t.curve.length - 1] : null;
  return h('tr', { dataset: { training: t.id } },
    h('td', {}, h('a', { href: `#/trainings/${encodeURIComponent(t.id)}` }, t.id)),
    h('td', {}, t.game),
    h('td', {}, t.defender.algorithm),
    h('td', {}, t.invader.algorithm),
    h('td', {}, h('span', { class: `status status-${t.status}` }, t.status)),
    h('td', { class: 'num' }, `${t.done.toLocaleString()} / ${t.iterations.toLocaleString()}`),
    h('td', { class: 'num' }, last ? num(last.mean_distance) : '–'),
    h('td', {}, when(t.created_at_ms)));
}

function numberInput(id, value, min, attrs = {}) {
  return h('input', { type: 'number', id, name: id, value, min, step: 1, inputmode: 'numeric', ...attrs });
}

export async function render(root, _params, _query, ctx) {
  document.title = 'Trainings · territory';
  root.append(h('h1', {}, 'Trainings'));

  let presets = [];
  try {
    ({ presets } = await api('/v1/presets', { signal: ctx.signal }));
  } catch (e) {
    if (e.name !== 'AbortError') showError(e, 'Loading the presets');
  }
  const preset = select({ id: 'train-preset', name: 'preset' }, presets.map((p) => [p.name, p.name]), 'paper-2x2');
  const defender = select({ id: 'train-defender', name: 'defender' }, LEARNERS, 'minimax-q');
  const invader = select({ id: 'train-invader', name: 'invader' }, LEARNERS, 'minimax-q');
  const iterations = numberInput('train-iterations', 20000, 1, { required: true });
  const seed = numberInput('train-seed', 1, 0, { required: true });
  const evalEvery = numberInput('train-eval-every', 1000, 1, { placeholder: 'a tenth of the run' });
  const evalEpisodes = numberInput('train-eval-episodes', 200, 0, { placeholder: '200' });
  const submit = h('button', { type: 'submit', id: 'train-start' }, 'Start training');
  const message = h('span', { class: 'muted', 'aria-live': 'polite' });
  const form = h('form', { class: 'panel', id: 'training-form', 'aria-labelledby': 'train-h' },
    h('h2', { id: 'train-h' }, 'Start a training'),
    h('p', { class: 'muted' }, 'A defender and an invader learn against each other; every few iterations the current policies are frozen and tested from the start position.'),
    h('div', { class: 'form-grid' },
      field('Game', preset),
      field('Defender learner', defender),
      field('Invader learner', invader),
      field('Iterations', iterations),
      field('Seed', seed),
      field('Test every (iterations)', evalEvery),
      field('Test episodes', evalEpisodes)),
    h('div', { class: 'form-actions' }, submit, message));
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    const body = {
      preset: preset.value,
      defender: defender.value,
      invader: invader.value,
      iterations: Number(iterations.value),
      seed: Number(seed.value),
    };
    if (evalEvery.value) body.eval_every = Number(evalEvery.value);
    if (evalEpisodes.value !== '') body.eval_episodes = Number(evalEpisodes.value);
    submit.disabled = true;
    message.textContent = 'Starting…';
    try {
      const job = await api('/v1/trainings', { body });
      // Its owner token cancels it: kept for the job's page.
      rememberOwner('training', job.id, job.owner_token);
      location.hash = `#/trainings/${encodeURIComponent(job.id)}`;
    } catch (e) {
      message.textContent = '';
      showError(e, 'Starting the training');
    } finally {
      submit.disabled = false;
    }
  });

  const body = h('tbody');
  root.append(form,
    h('section', { 'aria-labelledby': 'jobs-h' },
      h('h2', { id: 'jobs-h' }, 'Jobs'),
      h('div', { class: 'table-wrap' },
        h('table', { class: 'data', id: 'trainings-table' },
          h('thead', {}, h('tr', {}, ['Job', 'Game', 'Defender', 'Invader', 'Status', 'Iterations', 'Last test distance', 'Created'].map((t) => h('th', { scope: 'col' }, t)))),
          body))));
  let failed = false;
  async function load() {
    try {
      const { trainings } = await api('/v1/trainings', { signal: ctx.signal });
      const rows = trainings.slice().reverse().map(row);
      replaceRows(body, (rows.length ? rows : [h('tr', {}, h('td', { colspan: 8 }, 'No training jobs yet.'))]));
      failed = false;
    } catch (e) {
      if (e.name === 'AbortError') return;
      if (!failed) showError(e, 'Loading the trainings');
      failed = true;
    }
  }
  await load();
  const timer = setInterval(load, REFRESH_MS);
  ctx.onCleanup(() => clearInterval(timer));
}
