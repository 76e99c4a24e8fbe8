// One match: the board, live from the match's event stream, and a replay of its episodes
// (positions recomputed from the joint moves with the game's rules).

import { api, follow, seg } from '../api.js';
import { createBoard } from '../board.js';
import { h, num, showError, when } from '../dom.js';
import { cellName, describeOutcome, manhattan, outcomeOf, replayTrail } from '../game.js';
import { seatName } from './matches.js';

export function scoreLine(sc) {
  if (!sc) return '–';
  const parts = [`${sc.episodes} finished`, `${sc.captures} captures`, `${sc.invasions} invasions`];
  if (sc.truncations) parts.push(`${sc.truncations} truncated`);
  if (sc.abandoned) parts.push(`${sc.abandoned} abandoned`);
  parts.push(`mean distance ${num(sc.mean_distance)}`);
  return parts.join(', ');
}

function moveText(m) {
  if (!m) return 'no move yet';
  const t = m.timeouts && m.timeouts.length ? ` (timed out: ${m.timeouts.join(', ')})` : '';
  return `invader ${m.invader}, defender ${m.defender}${t}`;
}

export async function render(root, [id], _query, ctx) {
  document.title = `Match ${id} · territory`;
  const heading = h('h1', {}, `Match ${id}`);
  root.append(heading);
  let view;
  try {
    view = await api(`/v1/matches/${seg(id)}`, { signal: ctx.signal });
  } catch (e) {
    if (e.name !== 'AbortError') {
      showError(e, `Loading match ${id}`);
      root.append(h('p', {}, h('a', { href: '#/matches' }, 'Back to the matches')));
    }
    return;
  }
  const game = view.game;
  const live = createBoard(game, { label: 'Live board' });
  live.el.id = 'live-board';

  const status = h('span', { id: 'match-status', class: 'status' });
  const episode = h('output', { id: 'match-episode' });
  const step = h('output', { id: 'match-step' });
  const score = h('span', { id: 'match-score' });
  const lastMove = h('span', { id: 'match-last-move' });
  const outcome = h('p', { id: 'match-outcome', class: 'outcome', 'aria-live': 'polite' });
  const seats = h('span');
  const liveNote = h('span', { class: 'muted', id: 'live-note' }, 'connecting…');

  root.append(
    h('div', { class: 'split' },
      h('section', { class: 'panel', 'aria-labelledby': 'live-h' },
        h('h2', { id: 'live-h' }, 'The board ', liveNote),
        live.el,
        h('p', { class: 'legend-line' },
          h('span', { class: 'key invader' }, 'I'), ' invader ',
          h('span', { class: 'key defender' }, 'D'), ' defender ',
          h('span', { class: 'key territory' }, 'T'), ' territory ',
          h('span', { class: 'key capture' }), ' capture region'),
        outcome),
      h('section', { class: 'panel', 'aria-labelledby': 'info-h' },
        h('h2', { id: 'info-h' }, 'Match'),
        h('dl', { class: 'facts' },
          h('dt', {}, 'Game'), h('dd', {}, `${view.game_name} (${game.width}×${game.height}, ${game.capture.replace('_', ' ')} capture, territory ${cellName(game.territory)})`),
          h('dt', {}, 'Status'), h('dd', {}, status),
          h('dt', {}, 'Seats'), h('dd', {}, seats),
          h('dt', {}, 'Episode'), h('dd', {}, episode),
          h('dt', {}, 'Step'), h('dd', {}, step),
          h('dt', {}, 'Last move'), h('dd', {}, lastMove),
          h('dt', {}, 'Score'), h('dd', {}, score),
          h('dt', {}, 'Move deadline'), h('dd', {}, `${view.move_deadline_ms} ms`),
          h('dt', {}, 'Seed'), h('dd', {}, String(view.seed)),
          h('dt', {}, 'Created'), h('dd', {}, when(view.created_at_ms))))),
  );

  // The replay.
  const replayBoard = createBoard(game, { label: 'Replay board' });
  replayBoard.el.id = 'replay-board';
  const episodeSelect = h('select', { id: 'replay-episode' });
  const slider = h('input', { type: 'range', id: 'replay-move', min: 0, max: 0, value: 0, step: 1 });
  const sliderText = h('output', { id: 'replay-text', for: 'replay-move' });
  const prev = h('button', { type: 'button', 'aria-label': 'Previous move' }, '◀');
  const next = h('button', { type: 'button', 'aria-label': 'Next move' }, '▶');
  const replayBox = h('div', { class: 'replay-controls' },
    h('label', { class: 'field' }, h('span', { class: 'field-label' }, 'Episode'), episodeSelect),
    h('div', { class: 'slider-row' }, prev,
      h('label', { class: 'field grow' }, h('span', { class: 'field-label' }, 'Move'), slider), next),
    sliderText);
  const replayEmpty = h('p', { class: 'muted' }, 'No finished episode yet.');
  const replaySection = h('section', { class: 'panel', 'aria-labelledby': 'replay-h' },
    h('h2', { id: 'replay-h' }, 'Replay'), replayEmpty, replayBox, replayBoard.el);
  root.append(replaySection);

  let episodes = [];
  let trail = [];
  function showReplayMove() {
    const ep = episodes.find((e) => String(e.number) === episodeSelect.value);
    if (!ep) return;
    const k = Number(slider.value);
    const p = trail[k];
    replayBoard.update({ invader: p.invader, defender: p.defender, trail: trail.slice(0, k + 1) });
    let text = k === 0 ? `Start: invader ${cellName(p.invader)}, defender ${cellName(p.defender)}` : `Move ${k} of ${ep.moves.length}: ${moveText(ep.moves[k - 1])}`;
    if (k === ep.moves.length && ep.outcome) text += `. ${describeOutcome(ep.outcome, ep.distance)}.`;
    sliderText.textContent = text;
  }
  function chooseEpisode() {
    const ep = episodes.find((e) => String(e.number) === episodeSelect.value);
    if (!ep) return;
    trail = replayTrail(game, ep);
    slider.max = String(ep.moves.length);
    slider.value = String(ep.moves.length);
    slider.setAttribute('aria-valuetext', `move ${ep.moves.length}`);
    showReplayMove();
  }
  episodeSelect.addEventListener('change', chooseEpisode);
  slider.addEventListener('input', () => {
    slider.setAttribute('aria-valuetext', `move ${slider.value}`);
    showReplayMove();
  });
  prev.addEventListener('click', () => {
    slider.value = String(Math.max(0, Number(slider.value) - 1));
    showReplayMove();
  });
  next.addEventListener('click', () => {
    slider.value = String(Math.min(Number(slider.max), Number(slider.value) + 1));
    showReplayMove();
  });

  let loadedFinished = -1;
  async function loadReplay() {
    try {
      const r = await api(`/v1/matches/${seg(id)}/replay`, { signal: ctx.signal });
      const done = r.episodes.filter((e) => e.outcome);
      if (done.length === loadedFinished) return;
      loadedFinished = done.length;
      const keep = episodeSelect.value;
      episodes = done;
      episodeSelect.replaceChildren(...done.map((e) => h('option', { value: String(e.number) },
        `Episode ${e.number}: ${describeOutcome(e.outcome, e.distance)}, ${e.moves.length} moves`)));
      replayEmpty.hidden = done.length > 0;
      replayBox.hidden = done.length === 0;
      replayBoard.el.style.display = done.length ? '' : 'none';
      if (!done.length) return;
      episodeSelect.value = done.some((e) => String(e.number) === keep) ? keep : String(done[done.length - 1].number);
      chooseEpisode();
    } catch (e) {
      if (e.name !== 'AbortError') showError(e, 'Loading the replay');
    }
  }

  function show(v) {
    status.textContent = v.status;
    status.className = `status status-${v.status}`;
    seats.textContent = `invader: ${seatName(v.seats.invader)}, defender: ${seatName(v.seats.defender)}`;
    episode.textContent = String(v.episode);
    step.textContent = String(v.step);
    score.textContent = scoreLine(v.score);
    lastMove.textContent = moveText(v.last_move);
    const t = v.trail && v.trail.length ? v.trail : [{ invader: v.invader, defender: v.defender }];
    live.update({ invader: v.invader, defender: v.defender, trail: t });
    if (v.done) {
      const kind = outcomeOf(game, v.invader, v.defender) || 'truncated';
      outcome.textContent = `Episode ${v.episode}: ${describeOutcome(kind, manhattan(v.invader, game.territory))}.`;
    } else if (v.status !== 'open') {
      outcome.textContent = `The match is ${v.status}${v.forfeited_by ? ` (the ${v.forfeited_by} forfeited)` : ''}.`;
    } else {
      outcome.textContent = `Episode ${v.episode} in play.`;
    }
  }

  show(view);
  let endedSeen = view.score.episodes + view.score.abandoned;
  await loadReplay();
  const stop = follow(`/v1/matches/${seg(id)}/events`, {
    match: (v) => {
      liveNote.textContent = v.status === 'open' ? '(live)' : `(${v.status})`;
      show(v);
      const ended = v.score.episodes + v.score.abandoned;
      if (ended !== endedSeen) {
        endedSeen = ended;
        loadReplay();
      }
      return v.status !== 'open';
    },
  }, (e) => {
    liveNote.textContent = '(not live)';
    showError(e);
  });
  ctx.onCleanup(stop);
  if (view.status !== 'open') liveNote.textContent = `(${view.status})`;
}
