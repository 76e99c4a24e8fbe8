// The game's rules as the pages need them (see GAME.md): moves, the capture region, how an
// episode ends, and positions recomputed from a replay's joint moves. Cells are [x, y],
// x the column and y the row from the top-left.

export const ACTIONS = ['up', 'down', 'left', 'right', 'stay'];
const DELTA = { up: [0, -1], down: [0, 1], left: [-1, 0], right: [1, 0], stay: [0, 0] };

/** Where `action` takes a player on `cell` (a move off the grid leaves it in place). */
export function move(game, cell, action) {
  const [dx, dy] = DELTA[action] || [0, 0];
  const x = cell[0] + dx;
  const y = cell[1] + dy;
  if (x < 0 || y < 0 || x >= game.width || y >= game.height) return [cell[0], cell[1]];
  return [x, y];
}

export function sameCell(a, b) {
  return a[0] === b[0] && a[1] === b[1];
}

export function manhattan(a, b) {
  return Math.abs(a[0] - b[0]) + Math.abs(a[1] - b[1]);
}

/** Whether an invader on `invader` is inside the capture region of a defender on `defender`. */
export function captures(game, defender, invader) {
  if (game.capture === 'same_cell') return sameCell(defender, invader);
  return Math.max(Math.abs(defender[0] - invader[0]), Math.abs(defender[1] - invader[1])) <= 1;
}

/** The cells of the capture region around `defender`, on the grid. */
export function captureRegion(game, defender) {
  if (game.capture === 'same_cell') return [[defender[0], defender[1]]];
  const cells = [];
  for (let dy = -1; dy <= 1; dy++) {
    for (let dx = -1; dx <= 1; dx++) {
      const x = defender[0] + dx;
      const y = defender[1] + dy;
      if (x >= 0 && y >= 0 && x < game.width && y < game.height) cells.push([x, y]);
    }
  }
  return cells;
}

/** How a position ends the episode: `invasion`, `capture` or null (the game goes on). */
export function outcomeOf(game, invader, defender) {
  if (sameCell(invader, game.territory)) return 'invasion';
  if (captures(game, defender, invader)) return 'capture';
  return null;
}

/** Whether a position is one the players act in (not already over). */
export function isLive(game, invader, defender) {
  return outcomeOf(game, invader, defender) === null;
}

/**
 * The positions of a replayed episode: the start, then one after each joint move.
 * @returns {{invader: number[], defender: number[]}[]}
 */
export function replayTrail(game, episode) {
  let invader = episode.invader_start;
  let defender = episode.defender_start;
  const trail = [{ invader, defender }];
  for (const m of episode.moves) {
    invader = move(game, invader, m.invader);
    defender = move(game, defender, m.defender);
    trail.push({ invader, defender });
  }
  return trail;
}

/** A cell for people: "(x, y)". */
export function cellName(c) {
  return `(${c[0]}, ${c[1]})`;
}

/** An outcome for people. */
export function describeOutcome(kind, distance) {
  const d = distance === null || distance === undefined ? '' : ` at distance ${distance}`;
  switch (kind) {
    case 'capture':
      return `Captured${d}`;
    case 'invasion':
      return 'Invasion: the invader reached the territory';
    case 'truncated':
      return `Step cap reached${d}`;
    case 'abandoned':
      return 'Abandoned';
    default:
      return kind || 'In play';
  }
}
