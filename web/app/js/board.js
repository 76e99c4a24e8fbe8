// The grid drawn as SVG: the territory, the capture region around the defender, the path
// of the episode so far, both players, and an overlay layer for the policy page. The SVG
// scales with its container (viewBox); its root carries `data-invader`, `data-defender`
// and `data-trail` so that the drawn position can be read back, and an aria-label that
// says it in words.

import { s } from './dom.js';
import { captureRegion, cellName } from './game.js';

export const CELL = 10;

const centre = (c) => [c[0] * CELL + CELL / 2, c[1] * CELL + CELL / 2];

/**
 * A board for `game` (a game spec). `opts.onCell(cell)` makes the cells buttons (click,
 * Enter or Space); `opts.label` names the board.
 */
export function createBoard(game, opts = {}) {
  const w = game.width * CELL;
  const hgt = game.height * CELL;
  const pad = 1;
  const svg = s('svg', {
    class: 'board',
    viewBox: `${-pad} ${-pad} ${w + 2 * pad} ${hgt + 2 * pad}`,
    role: opts.onCell ? 'group' : 'img',
    'aria-label': opts.label || 'The grid',
  });
  const cells = s('g', { class: 'cells' });
  const region = s('g', { class: 'region' });
  const trail = s('g', { class: 'trail' });
  const overlay = s('g', { class: 'overlay' });
  const players = s('g', { class: 'players' });
  const cellEls = [];
  for (let y = 0; y < game.height; y++) {
    for (let x = 0; x < game.width; x++) {
      const isTerritory = x === game.territory[0] && y === game.territory[1];
      const rect = s('rect', {
        class: isTerritory ? 'cell territory' : 'cell',
        x: x * CELL,
        y: y * CELL,
        width: CELL,
        height: CELL,
        dataset: { x: String(x), y: String(y) },
      });
      if (opts.onCell) {
        // A grid of buttons with one tab stop: the arrow keys move between cells,
        // Enter or Space picks one.
        const name = `Cell ${cellName([x, y])}${isTerritory ? ', the territory' : ''}`;
        rect.setAttribute('tabindex', x === 0 && y === 0 ? '0' : '-1');
        rect.setAttribute('role', 'button');
        rect.setAttribute('aria-label', name);
        rect.classList.add('clickable');
        rect.addEventListener('click', () => {
          rove([x, y], false);
          opts.onCell([x, y]);
        });
        rect.addEventListener('keydown', (ev) => {
          const step = { ArrowUp: [0, -1], ArrowDown: [0, 1], ArrowLeft: [-1, 0], ArrowRight: [1, 0] }[ev.key];
          if (ev.key === 'Enter' || ev.key === ' ') {
            ev.preventDefault();
            opts.onCell([x, y]);
          } else if (step) {
            ev.preventDefault();
            const nx = Math.min(game.width - 1, Math.max(0, x + step[0]));
            const ny = Math.min(game.height - 1, Math.max(0, y + step[1]));
            rove([nx, ny], true);
          }
        });
      }
      cellEls.push(rect);
      cells.append(rect);
    }
  }
  const [tx, ty] = centre(game.territory);
  cells.append(s('text', { class: 'territory-mark', x: tx, y: ty + 1.6, 'text-anchor': 'middle', 'aria-hidden': 'true' }, 'T'));
  svg.append(cells, region, trail, overlay, players);

  let state = { invader: null, defender: null, trail: [] };

  /** Makes `c` the grid's one tab stop (and focuses it when `focus`). */
  function rove(c, focus) {
    for (const el of cellEls) el.setAttribute('tabindex', '-1');
    const el = cellEls[c[1] * game.width + c[0]];
    el.setAttribute('tabindex', '0');
    if (focus) el.focus();
  }

  function drawPlayers() {
    players.replaceChildren();
    region.replaceChildren();
    trail.replaceChildren();
    const { invader, defender } = state;
    if (defender && state.showRegion !== false) {
      for (const c of captureRegion(game, defender)) {
        region.append(s('rect', { class: 'capture', x: c[0] * CELL + 0.4, y: c[1] * CELL + 0.4, width: CELL - 0.8, height: CELL - 0.8 }));
      }
    }
    const path = state.trail || [];
    if (path.length > 1) {
      for (const role of ['defender', 'invader']) {
        // The two paths are drawn slightly apart so that both stay visible where they meet.
        const off = role === 'invader' ? -0.8 : 0.8;
        const pts = path.map((p) => centre(p[role]).map((v) => v + off).join(',')).join(' ');
        trail.append(s('polyline', { class: `path path-${role}`, points: pts }));
      }
    }
    if (defender) {
      const [dx, dy] = centre(defender);
      players.append(
        s('g', { class: 'player defender' },
          s('rect', { x: dx - 3.6, y: dy - 3.6, width: 7.2, height: 7.2, rx: 1.2 }),
          s('text', { x: dx, y: dy + 1.5, 'text-anchor': 'middle' }, 'D')),
      );
    }
    if (invader) {
      const [ix, iy] = centre(invader);
      players.append(
        s('g', { class: 'player invader' },
          s('circle', { cx: ix, cy: iy, r: 3 }),
          s('text', { x: ix, y: iy + 1.4, 'text-anchor': 'middle' }, 'I')),
      );
    }
    if (invader) svg.dataset.invader = invader.join(','); else delete svg.dataset.invader;
    if (defender) svg.dataset.defender = defender.join(','); else delete svg.dataset.defender;
    svg.dataset.trail = String(path.length);
    if (!opts.onCell) {
      const where = invader && defender
        ? `invader at ${cellName(invader)}, defender at ${cellName(defender)}, `
        : '';
      svg.setAttribute('aria-label', `${opts.label || 'The grid'}: ${game.width} by ${game.height}, ${where}territory at ${cellName(game.territory)}`);
    }
  }

  return {
    el: svg,
    overlay,
    /** Draws a position: `{invader, defender, trail, showRegion}` (any may be left out). */
    update(next) {
      state = { ...state, ...next };
      drawPlayers();
    },
    /** Marks cells with a class (e.g. the chosen cell on the policy page). */
    mark(cls, cellsToMark) {
      for (const el of cellEls) el.classList.remove(cls);
      for (const c of cellsToMark) {
        const el = cellEls[c[1] * game.width + c[0]];
        if (el) el.classList.add(cls);
      }
    },
    /** Makes `c` the cell that the Tab key reaches. */
    setTabStop(c) {
      if (opts.onCell) rove(c, false);
    },
    cellEl(c) {
      return cellEls[c[1] * game.width + c[0]];
    },
  };
}
