// Play: a person takes a seat against a server policy and plays with the keyboard
// (arrow keys or WASD, space to stay) or the on-screen pad.

import { api, seg } from '../api.js';
import { replaceQuery } from '../app.js';
import { createBoard } from '../board.js';
import { field, h, select, showError } from '../dom.js';
import { cellName, describeOutcome } from '../game.js';
import { scoreLine } from './match.js';

const KEYS = {
  ArrowUp: 'up', ArrowDown: 'down', ArrowLeft: 'left', ArrowRight: 'right',
  w: 'up', s: 'down', a: 'left', d: 'right', W: 'up', S: 'down', A: 'left', D: 'right',
  ' ': 'stay',
};
const PAD = [['up', '↑', 'Up'], ['left', '←', 'Left'], ['stay', 'stay', 'Stay'], ['right', '→', 'Right'], ['down', '↓', 'Down']];
/** The longest move deadline the server takes: a person may think. */
const DEADLINE_MS = 600000;

export async function render(root, _params, query, ctx) {
  document.title = 'Play · territory';
  root.append(h('h1', {}, 'Play'));
  let presets;
  let policies;
  try {
    [{ presets }, { policies }] = await Promise.all([
      api('/v1/presets', { signal: ctx.signal }),
      api('/v1/policies', { signal: ctx.signal }),
    ]);
  } catch (e) {
    if (e.name !== 'AbortError') showError(e, 'Loading the presets and policies');
    return;
  }

  const preset = select({ id: 'play-preset' }, presets.map((p) => [p.name, p.name]), query.get('preset') || 'paper-6x6');
  const seatInvader = h('input', { type: 'radio', name: 'seat', value: 'invader', id: 'seat-invader' });
  const seatDefender = h('input', { type: 'radio', name: 'seat', value: 'defender', id: 'seat-defender' });
  (query.get('seat') === 'defender' ? seatDefender : seatInvader).checked = true;
  const opponent = h('select', { id: 'play-opponent' });
  const seed = h('input', { type: 'number', id: 'play-seed', min: 0, step: 1, placeholder: 'random', inputmode: 'numeric' });
  const start = h('button', { type: 'submit', id: 'play-start' }, 'Take the seat');
  const mySeat = () => (seatDefender.checked ? 'defender' : 'invader');

  function fillOpponents(wanted) {
    const other = mySeat() === 'invader' ? 'defender' : 'invader';
    const fit = policies.filter((p) => p.game === preset.value && p.role === other);
    const pick = fit.find((p) => p.name === wanted) || fit.find((p) => p.algorithm === 'minimax-q') || fit[0];
    opponent.replaceChildren(...fit.map((p) => h('option', { value: p.name, selected: pick && p.name === pick.name }, p.name)));
    start.disabled = fit.length === 0;
  }
  fillOpponents(query.get('opponent'));
  preset.addEventListener('change', () => fillOpponents());
  seatInvader.addEventListener('change', () => fillOpponents());
  seatDefender.addEventListener('change', () => fillOpponents());

  const form = h('form', { class: 'panel', id: 'play-form', 'aria-labelledby': 'play-form-h' },
    h('h2', { id: 'play-form-h' }, 'New match'),
    h('div', { class: 'form-grid' },
      field('Game', preset),
      h('fieldset', {}, h('legend', {}, 'Your seat'),
        h('div', { class: 'checks' },
          h('label', {}, seatInvader, 'Invader'),
          h('label', {}, seatDefender, 'Defender'))),
      field('Opponent (server policy)', opponent),
      field('Seed', seed, 'leave empty for a random one')),
    h('div', { class: 'form-actions' }, start));
  const arena = h('div', { id: 'play-arena' });
  root.append(form, arena);

  let game = null;
  let session = null; // {id, token, role, obs, trail, pending, done}
  const onKey = (ev) => {
    if (!session) return;
    if (ev.altKey || ev.ctrlKey || ev.metaKey) return;
    const t = ev.target;
    if (t && (t.closest('input, select, textarea') || (t.closest('button, a') && (ev.key === ' ' || ev.key === 'Enter')))) return;
    if (session.done && (ev.key === 'Enter' || ev.key === 'n' || ev.key === 'N')) {
      ev.preventDefault();
      nextEpisode();
      return;
    }
    const action = KEYS[ev.key];
    if (!action) return;
    ev.preventDefault();
    play(action);
  };
  document.addEventListener('keydown', onKey);
  ctx.onCleanup(() => document.removeEventListener('keydown', onKey));

  const board = { current: null };
  const stepOut = h('output', { id: 'play-step' });
  const episodeOut = h('output', { id: 'play-episode' });
  const said = h('p', { id: 'play-said', class: 'play-status', 'aria-live': 'polite' });
  const outcome = h('p', { id: 'play-outcome', class: 'outcome big', 'aria-live': 'polite' });
  const score = h('p', { id: 'play-score', class: 'play-status' });
  const pad = h('div', { class: 'pad', role: 'group', 'aria-label': 'Moves' });
  const padButtons = {};
  for (const [action, glyph, name] of PAD) {
    const b = h('button', { type: 'button', class: action, 'aria-label': name, dataset: { action }, onclick: () => play(action) }, glyph);
    padButtons[action] = b;
    pad.append(b);
  }
  const next = h('button', { type: 'button', id: 'play-next', onclick: () => nextEpisode() }, 'Next episode');
  const leave = h('button', { type: 'button', class: 'secondary', id: 'play-leave', onclick: () => leaveMatch() }, 'Leave the match');
  const watch = h('a', {});

  function drawObservation() {
    const o = session.obs;
    board.current.update({ invader: o.invader, defender: o.defender, trail: session.trail });
    stepOut.textContent = String(o.step);
    episodeOut.textContent = String(o.episode);
    for (const [action, b] of Object.entries(padButtons)) {
      b.disabled = session.done || !o.legal_actions.includes(action);
      b.hidden = !o.legal_actions.includes(action);
    }
    next.hidden = !session.done;
  }

  async function refreshScore() {
    try {
      const v = await api(`/v1/matches/${seg(session.id)}`, { signal: ctx.signal });
      score.textContent = `Score: ${scoreLine(v.score)}.`;
      if (v.status !== 'open') {
        outcome.textContent = `The match is ${v.status}.`;
        session.done = true;
        next.hidden = true;
      }
    } catch (e) {
      if (e.name !== 'AbortError') showError(e, 'Loading the score');
    }
  }

  async function play(action) {
    if (!session || session.pending) return;
    if (session.done) {
      said.textContent = 'The episode is over: press Enter (or Next episode) for the next one.';
      return;
    }
    if (!session.obs.legal_actions.includes(action)) {
      said.textContent = `The ${session.role} cannot ${action} in this game; its moves are ${session.obs.legal_actions.join(', ')}.`;
      return;
    }
    session.pending = true;
    try {
      const r = await api(`/v1/matches/${seg(session.id)}/step`, { body: { action, step: session.obs.step }, token: session.token });
      session.obs = r.observation;
      session.trail.push({ invader: r.observation.invader, defender: r.observation.defender });
      session.done = r.done || r.match_status !== 'open';
      const other = session.role === 'invader' ? 'defender' : 'invader';
      const timedOut = r.timeouts.length ? ` (timed out: ${r.timeouts.join(', ')})` : '';
      said.textContent = `You played ${r.actions[session.role]}, the ${other} played ${r.actions[other]}${timedOut}.`;
      if (r.done && r.outcome) {
        outcome.textContent = `${describeOutcome(r.outcome.kind, r.outcome.distance)}. Your reward: ${r.reward}.`;
        refreshScore();
      } else if (r.match_status !== 'open') {
        outcome.textContent = `The match is ${r.match_status}.`;
      }
      drawObservation();
    } catch (e) {
      showError(e, `Playing ${action}`);
    } finally {
      session.pending = false;
    }
  }

  async function nextEpisode() {
    if (!session || session.pending) return;
    session.pending = true;
    try {
      const { observation } = await api(`/v1/matches/${seg(session.id)}/reset`, { method: 'POST', token: session.token });
      session.obs = observation;
      session.trail = [{ invader: observation.invader, defender: observation.defender }];
      session.done = observation.done;
      outcome.textContent = '';
      said.textContent = `Episode ${observation.episode}: your move.`;
      drawObservation();
      document.getElementById('play-area')?.focus();
    } catch (e) {
      showError(e, 'Starting the next episode');
    } finally {
      session.pending = false;
    }
  }

  async function leaveMatch() {
    if (!session) return;
    const s = session;
    try {
      await api(`/v1/matches/${seg(s.id)}`, { method: 'DELETE', token: s.token });
    } catch (e) {
      if (e.code !== 'match_over') showError(e, 'Leaving the match');
    }
    session = null;
    arena.replaceChildren(h('p', {}, 'You left the match. ', h('a', { href: `#/matches/${encodeURIComponent(s.id)}` }, 'See it'), '.'));
  }

  // Leaving the page (or closing the tab) closes an open match: nobody could play its seat.
  const closeOnLeave = () => {
    if (session) {
      fetch(`/v1/matches/${seg(session.id)}`, { method: 'DELETE', headers: { authorization: `Bearer ${session.token}` }, keepalive: true }).catch(() => {});
      session = null;
    }
  };
  window.addEventListener('pagehide', closeOnLeave);
  ctx.onCleanup(() => {
    window.removeEventListener('pagehide', closeOnLeave);
    closeOnLeave();
  });

  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    const role = mySeat();
    const other = role === 'invader' ? 'defender' : 'invader';
    const body = {
      preset: preset.value,
      [role]: { remote: true },
      [other]: { policy: opponent.value },
      move_deadline_ms: DEADLINE_MS,
    };
    if (seed.value !== '') body.seed = Number(seed.value);
    start.disabled = true;
    try {
      if (session) await leaveMatch();
      const created = await api('/v1/matches', { body });
      game = presets.find((p) => p.name === preset.value).game;
      const obs = created.observations[role] || created.observation;
      session = {
        id: created.id,
        token: created.seats[role].token,
        role,
        obs,
        trail: [{ invader: obs.invader, defender: obs.defender }],
        pending: false,
        done: obs.done,
      };
      replaceQuery({ preset: preset.value, seat: role, opponent: opponent.value });
      board.current = createBoard(game, { label: 'Your game' });
      board.current.el.id = 'play-board';
      watch.href = `#/matches/${encodeURIComponent(created.id)}`;
      watch.textContent = `match ${created.id}`;
      const me = role === 'invader' ? 'the red circle (I)' : 'the blue square (D)';
      const goal = role === 'invader'
        ? `reach the territory ${cellName(game.territory)} without being caught`
        : 'catch the invader as far from the territory as you can';
      arena.replaceChildren(
        h('div', { class: 'split' },
          h('section', { class: 'panel', id: 'play-area', tabindex: '-1', 'aria-labelledby': 'play-h' },
            h('h2', { id: 'play-h' }, `You are the ${role}`),
            board.current.el,
            outcome,
            said,
            pad,
            h('div', { class: 'form-actions', style: 'justify-content:center' }, next, leave)),
          h('section', { class: 'panel', 'aria-labelledby': 'how-h' },
            h('h2', { id: 'how-h' }, 'How to play'),
            h('p', {}, `You are ${me}: ${goal}. Both players move at the same time; the opponent is ${opponent.value}.`),
            h('p', {}, 'Keys: ', h('kbd', {}, '↑'), ' ', h('kbd', {}, '↓'), ' ', h('kbd', {}, '←'), ' ', h('kbd', {}, '→'), ' or ',
              h('kbd', {}, 'W'), ' ', h('kbd', {}, 'A'), ' ', h('kbd', {}, 'S'), ' ', h('kbd', {}, 'D'), '; ', h('kbd', {}, 'Space'), ' to stay (when your role may); ',
              h('kbd', {}, 'Enter'), ' for the next episode.'),
            h('dl', { class: 'facts' },
              h('dt', {}, 'Episode'), h('dd', {}, episodeOut),
              h('dt', {}, 'Step'), h('dd', {}, stepOut),
              h('dt', {}, 'Match'), h('dd', {}, watch),
              h('dt', {}, 'Move time'), h('dd', {}, `${DEADLINE_MS / 60000} minutes a move`)),
            score)),
      );
      outcome.textContent = '';
      said.textContent = 'Your move.';
      score.textContent = 'Score: no episode finished yet.';
      drawObservation();
      document.getElementById('play-area').focus();
    } catch (e) {
      showError(e, 'Starting the match');
    } finally {
      start.disabled = false;
    }
  });
}
