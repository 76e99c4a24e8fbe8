/**
 * A greedy agent for either seat: `agent(observation) -> action`. It keeps no state, so
 * the same function plays over the Play stream, over unary gRPC or REST, or offline.
 *
 * - As the invader it takes the move that brings it closest to the territory (Manhattan
 *   distance), and among those the one that keeps it farthest from the defender.
 * - As the defender it takes the move that brings it closest to the invader (Chebyshev
 *   distance, the capture region's), and among those the one nearest the territory.
 *
 * Without the game's size a move off the grid is taken to succeed; give `game` (the
 * match's spec: `PlaySession.match.game`) and such a move is known to leave the player
 * where it is.
 */

import type { Action, Cell, GameSpec, Observation } from "territory-client";

/** The grid's size, when known. */
export type Bounds = Pick<GameSpec, "width" | "height">;

/** Where `action` takes a player standing on `from`. */
export function moved(from: Cell, action: Action, bounds?: Bounds): Cell {
  const [dx, dy] = { up: [0, -1], down: [0, 1], left: [-1, 0], right: [1, 0], stay: [0, 0] }[action];
  const to = { x: from.x + (dx as number), y: from.y + (dy as number) };
  if (bounds && (to.x < 0 || to.y < 0 || to.x >= bounds.width || to.y >= bounds.height)) return { ...from };
  return to;
}

/** Manhattan distance. */
export function manhattan(a: Cell, b: Cell): number {
  return Math.abs(a.x - b.x) + Math.abs(a.y - b.y);
}

/** Chebyshev distance (the capture region is the cells at distance <= 1). */
export function chebyshev(a: Cell, b: Cell): number {
  return Math.max(Math.abs(a.x - b.x), Math.abs(a.y - b.y));
}

/** The legal action with the smallest `cost` (the first of the ties, in the server's order). */
function cheapest(actions: readonly Action[], cost: (a: Action) => [number, number]): Action {
  let best: Action | undefined;
  let bestCost: [number, number] = [Infinity, Infinity];
  for (const a of actions) {
    const c = cost(a);
    if (c[0] < bestCost[0] || (c[0] === bestCost[0] && c[1] < bestCost[1])) {
      best = a;
      bestCost = c;
    }
  }
  if (best === undefined) throw new Error("the observation has no legal action");
  return best;
}

/** The greedy action of the seat that sees `observation`. */
export function agent(observation: Observation, game?: Bounds): Action {
  const { invader, defender, territory, legal_actions: legal } = observation;
  if (observation.role === "invader") {
    return cheapest(legal, (a) => {
      const next = moved(invader, a, game);
      return [manhattan(next, territory), -chebyshev(next, defender)];
    });
  }
  return cheapest(legal, (a) => {
    const next = moved(defender, a, game);
    return [chebyshev(next, invader), manhattan(next, territory)];
  });
}
