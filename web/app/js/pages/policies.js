// Policies: a policy's action distribution in every cell of the grid for a chosen cell of
// the opponent (click a cell to move the opponent), beside the exact Nash policy of the
// same role. Arrows are scaled by probability; `stay` is a circle.

import { api, seg } from '../api.js';
import { replaceQuery } from '../app.js';
import { CELL, createBoard } from '../board.js';
import { h, num, s, select, showError } from '../dom.js';
import { captureRegion, cellName, isLive } from '../game.js';

const DIRS = { up: [0, -1], down: [0, 1], left: [-1, 0], right: [1, 0] };

/** The policy document as a lookup: (player cell, opponent cell) -> probabilities. */
function tableOf(doc) {
  const byState = new Map();
  for (const st of doc.states) byState.set(`${st.invader}|${st.defender}`, st.probs);
  return {
    role: doc.role,
    actions: doc.actions,
    probs(player, opponent) {
      const [inv, def] = doc.role === 'invader' ? [player, opponent] : [opponent, player];
      return byState.get(`${inv}|${def}`) || null;
    },
  };
}

/** Draws one cell's distribution into `g` (arrows from the centre, a circle for stay). */
function drawDistribution(g, cell, actions, probs) {
  const cx = cell[0] * CELL + CELL / 2;
  const cy = cell[1] * CELL + CELL / 2;
  const parts = [];
  actions.forEach((a, i) => {
    const p = probs[i];
    parts.push(`${a} ${num(p)}`);
    if (p < 0.005) return;
    if (a === 'stay') {
      g.append(s('circle', { class: 'stay-dot arrow-stay', cx, cy, r: 0.6 + 3 * p }));
      return;
    }
    const [dx, dy] = DIRS[a];
    const len = 0.8 + 3.4 * p;
    const head = 0.7 + 0.9 * p;
    const ex = cx + dx * len;
    const ey = cy + dy * len;
    // The head: a triangle whose tip is `head` beyond the end of the shaft.
    const tx = ex + dx * head;
    const ty = ey + dy * head;
    const px = -dy * head * 0.75;
    const py = dx * head * 0.75;
    g.append(
      s('g', { class: 'arrow', dataset: { action: a, p: p.toFixed(3) } },
        s('line', { x1: cx, y1: cy, x2: ex, y2: ey, 'stroke-width': 0.35 + 0.6 * p }),
        s('polygon', { points: `${tx},${ty} ${ex + px},${ey + py} ${ex - px},${ey - py}` })),
    );
  });
  g.append(s('title', {}, `At ${cellName(cell)}: ${parts.join(', ')}`));
}

function drawPolicy(board, game, table, opponent) {
  board.overlay.replaceChildren();
  const dead = [];
  for (let y = 0; y < game.height; y++) {
    for (let x = 0; x < game.width; x++) {
      const cell = [x, y];
      const [inv, def] = table.role === 'invader' ? [cell, opponent] : [opponent, cell];
      const probs = isLive(game, inv, def) ? table.probs(cell, opponent) : null;
      if (!probs) {
        dead.push(cell);
        continue;
      }
      const g = s('g', { class: 'dist', dataset: { cell: cell.join(',') } });
      drawDistribution(g, cell, table.actions, probs);
      board.overlay.append(g);
    }
  }
  board.mark('dead', dead);
  board.mark('chosen', [opponent]);
  board.setTabStop(opponent);
  // The opponent, drawn on its cell; the defender's capture region when it is the opponent.
  if (table.role === 'invader') board.update({ defender: opponent, invader: null, trail: [] });
  else board.update({ invader: opponent, defender: null, trail: [], showRegion: false });
}

function defaultOpponent(game, role) {
  const start = role === 'invader' ? game.defender_start : game.invader_start;
  return Array.isArray(start) ? start : [0, 0];
}

export async function render(root, _params, query, ctx) {
  document.title = 'Policies · territory';
  root.append(
    h('h1', {}, 'Policies'),
    h('p', {}, 'Pick a policy, then click a cell to put the opponent there (or Tab to the grid, move with the arrow keys and press Enter). Each cell shows the action distribution of the chosen player standing in that cell: arrows scaled by probability, a circle for staying. Greyed cells are positions where the episode is already over.'),
  );
  let list;
  try {
    ({ policies: list } = await api('/v1/policies', { signal: ctx.signal }));
  } catch (e) {
    if (e.name !== 'AbortError') showError(e, 'Loading the policies');
    return;
  }
  if (!list.length) {
    root.append(h('p', {}, 'No policies yet.'));
    return;
  }
  const byGame = new Map();
  for (const p of list) {
    if (!byGame.has(p.game)) byGame.set(p.game, []);
    byGame.get(p.game).push(p);
  }
  const chooser = h('select', { id: 'policy-select' },
    [...byGame].map(([gameName, ps]) => h('optgroup', { label: gameName },
      ps.map((p) => h('option', { value: p.name }, p.name)))));
  // `name` may also be a policy id (tournaments and trainings name policies by id).
  const wanted = query.get('name');
  const found = list.find((p) => p.name === wanted || p.id === wanted)
    || list.find((p) => p.name === 'paper-6x6/defender/minimax-q') || list[0];
  chooser.value = found.name;
  const facts = h('dl', { class: 'facts', id: 'policy-facts' });
  const where = h('p', { id: 'opponent-text', 'aria-live': 'polite' });
  const boards = h('div', { class: 'split', id: 'policy-boards' });
  root.append(
    h('div', { class: 'panel' },
      h('div', { class: 'form-grid' }, h('label', { class: 'field wide' }, h('span', { class: 'field-label' }, 'Policy'), chooser)),
      facts, where),
    boards,
  );

  let opponent = null;
  let shown = null; // {game, mine, nash, boards}
  const at = (query.get('at') || '').split(',').map(Number);

  function redraw() {
    if (!shown) return;
    const { game, role } = shown;
    const other = role === 'invader' ? 'defender' : 'invader';
    where.textContent = `The ${other} is at ${cellName(opponent)}; the arrows show the ${role}\u2019s moves.`;
    for (const b of shown.boards) drawPolicy(b.board, game, b.table, opponent);
    replaceQuery({ name: chooser.value, at: opponent.join(',') });
  }

  async function load() {
    const name = chooser.value;
    let doc;
    try {
      doc = await api(`/v1/policies/${seg(name)}`, { signal: ctx.signal });
    } catch (e) {
      if (e.name !== 'AbortError') showError(e, `Loading policy ${name}`);
      return;
    }
    if (chooser.value !== name) return;
    const p = doc.policy;
    const game = doc.document.game;
    const role = p.role;
    const tables = [{ title: `${name}`, table: tableOf(doc.document), id: 'policy-board' }];
    const nashName = `${p.game}/${role}/nash`;
    let nashNote = null;
    if (p.game !== 'custom' && nashName !== name) {
      try {
        const nash = await api(`/v1/policies/${seg(nashName)}`, { signal: ctx.signal });
        tables.push({ title: `${nashName} (exact Nash)`, table: tableOf(nash.document), id: 'nash-board' });
      } catch (e) {
        if (e.name === 'AbortError') return;
        nashNote = `The Nash policy ${nashName} could not be loaded: ${e.describe ? e.describe() : e.message}`;
      }
    } else if (nashName === name) {
      nashNote = 'This is the exact Nash policy itself.';
    } else {
      nashNote = 'A custom game has no reference Nash policy on the server.';
    }
    if (chooser.value !== name) return;
    const factItems = [
      h('dt', {}, 'Role'), h('dd', {}, role),
      h('dt', {}, 'Game'), h('dd', {}, `${p.game} (${game.width}×${game.height})`),
      h('dt', {}, 'Algorithm'), h('dd', {}, p.algorithm),
      h('dt', {}, 'Exploitability'), h('dd', { id: 'policy-exploitability' }, p.exploitability === null ? '–' : num(p.exploitability, 4)),
      h('dt', {}, 'Training'), h('dd', {}, p.iterations ? `${p.iterations.toLocaleString()} iterations, seed ${p.seed}` : 'constructed'),
    ];
    facts.replaceChildren(...factItems);
    // The opponent stays where it is while the grid and the role stay; the first view
    // takes it from the address (`at=x,y`).
    if (!shown) {
      const fits = at.length === 2 && at.every((v) => Number.isInteger(v) && v >= 0) && at[0] < game.width && at[1] < game.height;
      opponent = fits ? at : defaultOpponent(game, role);
    } else if (shown.role !== role || shown.game.width !== game.width || shown.game.height !== game.height) {
      opponent = defaultOpponent(game, role);
    }
    const made = tables.map((t) => {
      const board = createBoard(game, {
        label: `${t.title}: click a cell to put the opponent there`,
        onCell: (c) => {
          opponent = c;
          redraw();
        },
      });
      board.el.id = t.id;
      return { ...t, board };
    });
    boards.replaceChildren(...made.map((t) => h('section', { class: 'panel' },
      h('h2', {}, t.title), t.board.el)));
    if (nashNote) boards.append(h('section', { class: 'panel' }, h('p', { class: 'muted' }, nashNote)));
    shown = { game, role, boards: made };
    redraw();
  }
  chooser.addEventListener('change', load);
  await load();
}
