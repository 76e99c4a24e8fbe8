// The rules the pages apply themselves (replays, capture regions, live cells), checked
// against the rule book without a browser.

import assert from 'node:assert/strict';
import { test } from 'node:test';
import { captureRegion, captures, isLive, move, outcomeOf, replayTrail } from '../../app/js/game.js';

const six = { width: 6, height: 6, territory: [4, 4], capture: 'neighbourhood' };
const two = { width: 2, height: 2, territory: [1, 1], capture: 'same_cell' };

test('a move off the grid leaves the player where it is', () => {
  assert.deepEqual(move(six, [0, 0], 'up'), [0, 0]);
  assert.deepEqual(move(six, [0, 0], 'left'), [0, 0]);
  assert.deepEqual(move(six, [5, 5], 'down'), [5, 5]);
  assert.deepEqual(move(six, [2, 3], 'up'), [2, 2]);
  assert.deepEqual(move(six, [2, 3], 'right'), [3, 3]);
  assert.deepEqual(move(six, [2, 3], 'stay'), [2, 3]);
});

test('the neighbourhood is the 3x3 block around the defender, cut by the grid', () => {
  assert.equal(captureRegion(six, [2, 2]).length, 9);
  assert.equal(captureRegion(six, [0, 5]).length, 4);
  assert.ok(captures(six, [2, 2], [3, 3]));
  assert.ok(!captures(six, [2, 2], [4, 2]));
  assert.deepEqual(captureRegion(two, [1, 0]), [[1, 0]]);
  assert.ok(captures(two, [1, 0], [1, 0]) && !captures(two, [1, 0], [0, 0]));
});

test('the territory counts before a capture', () => {
  assert.equal(outcomeOf(six, [4, 4], [4, 5]), 'invasion');
  assert.equal(outcomeOf(six, [3, 4], [4, 5]), 'capture');
  assert.equal(outcomeOf(six, [0, 0], [0, 5]), null);
  assert.ok(!isLive(two, [1, 1], [0, 1]));
});

test('a replay recomputes every position from the joint moves', () => {
  const trail = replayTrail(six, {
    invader_start: [0, 0],
    defender_start: [0, 5],
    moves: [{ invader: 'right', defender: 'up' }, { invader: 'up', defender: 'left' }, { invader: 'down', defender: 'right' }],
  });
  assert.deepEqual(trail.map((p) => [p.invader, p.defender]), [
    [[0, 0], [0, 5]],
    [[1, 0], [0, 4]],
    [[1, 0], [0, 4]],
    [[1, 1], [1, 4]],
  ]);
});
