// The web application in a real browser against the real server: every page opens, a
// match advances live, a person plays by keyboard, a tournament's standings appear, the
// policy page draws arrows, a training draws its curve.

import assert from 'node:assert/strict';
import { after, before, describe, test } from 'node:test';
import { launchBrowser, openPage, rest, screenshot, startServer } from './harness.js';

let server;
let browser;

before(async () => {
  server = await startServer();
  browser = await launchBrowser();
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

/** Opens `hash` on a fresh page; `fn(page)` runs; no script error may happen. */
async function withPage(hash, fn, size) {
  const { page, errors, close } = await openPage(browser, size);
  try {
    await page.goto(`${server.base}/${hash}`);
    await fn(page);
    assert.deepEqual(errors, [], 'no script errors on the page');
  } finally {
    await close();
  }
}

async function remoteInvaderMatch(extra = {}) {
  return rest(server.base, '/v1/matches', {
    body: {
      preset: 'paper-6x6',
      invader: { remote: true },
      defender: { policy: 'paper-6x6/defender/minimax-q' },
      seed: 7,
      move_deadline_ms: 60000,
      ...extra,
    },
  });
}

describe('pages', () => {
  test('the start page links every page', async () => {
    await withPage('', async (page) => {
      for (const name of ['Matches', 'Tournaments', 'Policies', 'Trainings', 'Play']) {
        assert.equal(await page.getByRole('navigation', { name: 'Main' }).getByRole('link', { name }).count(), 1);
      }
      await page.getByRole('heading', { name: 'Guarding a territory' }).waitFor();
      await screenshot(page, 'home');
    });
  });

  test('an unknown match shows the API error on the page', async () => {
    const { page, close } = await openPage(browser);
    try {
      await page.goto(`${server.base}/#/matches/m_nope`);
      const alert = page.locator('#errors .error');
      await alert.waitFor();
      assert.match(await alert.textContent(), /match_not_found/);
    } finally {
      await close();
    }
  });
});

describe('matches', () => {
  test('the list shows a live match', async () => {
    const created = await remoteInvaderMatch();
    await withPage('#/matches', async (page) => {
      const row = page.locator(`tr[data-match="${created.id}"]`);
      await row.waitFor();
      assert.match(await row.textContent(), /open/);
      await screenshot(page, 'matches');
    });
  });

  test('a match page follows the moves live', async () => {
    const created = await remoteInvaderMatch();
    const token = created.seats.invader.token;
    await withPage(`#/matches/${created.id}`, async (page) => {
      const board = page.locator('#live-board');
      await page.locator('#live-note', { hasText: 'live' }).waitFor();
      assert.equal(await board.getAttribute('data-invader'), '0,0');
      assert.equal(await board.getAttribute('data-defender'), '0,5');
      assert.equal(await page.locator('#match-step').textContent(), '0');
      let obs = created.observation;
      const seen = [];
      for (const action of ['right', 'right', 'down']) {
        const r = await rest(server.base, `/v1/matches/${created.id}/step`, { body: { action, step: obs.step }, token });
        obs = r.observation;
        await page.waitForFunction(
          ([step, inv]) => document.querySelector('#match-step')?.textContent === String(step)
            && document.querySelector('#live-board')?.dataset.invader === inv,
          [obs.step, obs.invader.join(',')],
        );
        seen.push(await board.getAttribute('data-defender'));
        if (r.done) break;
      }
      assert.equal(await board.getAttribute('data-trail'), String(obs.step + 1), 'the trail has every position');
      assert.notEqual(await board.getAttribute('data-invader'), '0,0');
      await screenshot(page, 'match-live');
    });
  });

  test('a finished episode can be replayed with the slider', async () => {
    const created = await remoteInvaderMatch();
    const token = created.seats.invader.token;
    let obs = created.observation;
    let moves = 0;
    // Walk right along the top row, then down: the episode ends (capture or invasion).
    for (let i = 0; i < 40; i++) {
      const action = obs.invader[0] < 5 ? 'right' : 'down';
      const r = await rest(server.base, `/v1/matches/${created.id}/step`, { body: { action, step: obs.step }, token });
      obs = r.observation;
      moves++;
      if (r.done) break;
    }
    assert.ok(obs.done, 'the episode ended');
    await withPage(`#/matches/${created.id}`, async (page) => {
      const slider = page.locator('#replay-move');
      await page.locator('#replay-episode option').first().waitFor({ state: 'attached' });
      assert.equal(await slider.getAttribute('max'), String(moves));
      const board = page.locator('#replay-board');
      assert.equal(await board.getAttribute('data-invader'), obs.invader.join(','));
      await slider.fill('0');
      assert.equal(await board.getAttribute('data-invader'), '0,0');
      await slider.fill('1');
      assert.equal(await board.getAttribute('data-invader'), '1,0');
      assert.match(await page.locator('#replay-text').textContent(), /Move 1 of/);
      await screenshot(page, 'match-replay');
    });
  });
});
