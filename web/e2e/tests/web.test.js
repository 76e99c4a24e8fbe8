// The web application in a real browser against the real server: every page opens, a
// match advances live, a person plays by keyboard, a tournament's standings appear, the
// policy page draws arrows, a training draws its curve; the browser that created a
// tournament or a training (it keeps the owner token) cancels it from its page, and any
// other is told who may.

import assert from 'node:assert/strict';
import { after, before, describe, test } from 'node:test';
import { axe, launchBrowser, openPage, rest, screenshot, startServer } from './harness.js';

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

/**
 * Records every status the element at `selector` shows (its `data-status`) from now on;
 * resolves to a function that returns them.
 */
async function recordStatuses(page, selector) {
  await page.evaluate((sel) => {
    const el = document.querySelector(sel);
    window.__statuses = [el.dataset.status];
    new MutationObserver(() => window.__statuses.push(el.dataset.status))
      .observe(el, { attributes: true, attributeFilter: ['data-status'] });
  }, selector);
  return () => page.evaluate(() => window.__statuses);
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

describe('accessibility', () => {
  // axe-core's rules on every page; a serious or critical violation fails.
  for (const [hash, ready] of [
    ['#/', 'h1'],
    ['#/matches', '#matches-table'],
    ['#/policies', '#policy-board .arrow'],
    ['#/trainings', '#training-form'],
    ['#/tournaments', '#tournament-form'],
    ['#/play', '#play-form'],
  ]) {
    test(`${hash} has no serious axe violations`, async () => {
      await withPage(hash, async (page) => {
        await page.locator(ready).first().waitFor();
        const found = await axe(page);
        assert.deepEqual(found, [], 'axe violations');
      });
    });
  }

  test('a match page and the play board have no serious axe violations', async () => {
    const created = await remoteInvaderMatch();
    await withPage(`#/matches/${created.id}`, async (page) => {
      await page.locator('#live-note', { hasText: 'live' }).waitFor();
      assert.deepEqual(await axe(page), []);
    });
    await withPage('#/play', async (page) => {
      await page.locator('#play-opponent option').first().waitFor({ state: 'attached' });
      await page.getByRole('button', { name: 'Take the seat' }).click();
      await page.locator('#play-board').waitFor();
      assert.deepEqual(await axe(page), []);
    });
  });
});

describe('phone width', () => {
  for (const [hash, ready] of [
    ['#/', 'h1'],
    ['#/matches', '#matches-table'],
    ['#/policies', '#policy-board .arrow'],
    ['#/trainings', '#training-form'],
    ['#/tournaments', '#tournament-form'],
    ['#/play', '#play-form'],
  ]) {
    test(`${hash} fits a 360 px wide screen`, async () => {
      await withPage(hash, async (page) => {
        await page.locator(ready).first().waitFor();
        const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
        assert.ok(overflow <= 0, `no horizontal scrolling (${overflow} px too wide)`);
        for (const board of await page.locator('svg.board').all()) {
          const box = await board.boundingBox();
          assert.ok(box.width <= 360 && box.width >= 200, `the grid scales (${box.width} px)`);
        }
        await screenshot(page, `phone-${hash.replace(/[#/]/g, '') || 'home'}`);
      }, { width: 360, height: 740 });
    });
  }
});

describe('phone width, pages of one thing', () => {
  async function fits(page, name) {
    const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
    assert.ok(overflow <= 0, `no horizontal scrolling (${overflow} px too wide)`);
    await screenshot(page, `phone-${name}`);
  }

  test('a match page fits a 360 px wide screen', async () => {
    const created = await remoteInvaderMatch();
    await withPage(`#/matches/${created.id}`, async (page) => {
      await page.locator('#live-note', { hasText: 'live' }).waitFor();
      const box = await page.locator('#live-board').boundingBox();
      assert.ok(box.width <= 360 && box.width >= 200, `the grid scales (${box.width} px)`);
      await fits(page, 'match');
    }, { width: 360, height: 740 });
  });

  test('a tournament page fits a 360 px wide screen', async () => {
    const probe = await fetch(`${server.base}/v1/tournaments`);
    assert.equal(probe.status, 200, `GET /v1/tournaments answers ${probe.status}`);
    const created = await rest(server.base, '/v1/tournaments', {
      body: { preset: 'paper-2x2', episodes: 5, seed: 3, entrants: [{ name: 'nash', policy: 'nash' }, { name: 'random', policy: 'random' }] },
    });
    await withPage(`#/tournaments/${created.id}`, async (page) => {
      await page.locator('#tournament-status[data-status="finished"]').waitFor();
      await fits(page, 'tournament');
    }, { width: 360, height: 740 });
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
      // The heading says what the panel is, then whether it is live: never "Live (live)".
      await page.locator('#live-note', { hasText: '(live)' }).waitFor();
      assert.equal((await page.locator('#live-h').textContent()).trim(), 'The board (live)');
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

describe('play', () => {
  test('a person plays the invader by keyboard', async () => {
    await withPage('#/play', async (page) => {
      await page.locator('#play-opponent option').first().waitFor({ state: 'attached' });
      await page.selectOption('#play-preset', 'paper-6x6');
      await page.check('#seat-invader');
      await page.selectOption('#play-opponent', 'paper-6x6/defender/minimax-q');
      await page.fill('#play-seed', '3');
      await page.getByRole('button', { name: 'Take the seat' }).click();
      const board = page.locator('#play-board');
      await board.waitFor();
      assert.equal(await board.getAttribute('data-invader'), '0,0');
      assert.equal(await page.locator('#play-step').textContent(), '0');
      await page.keyboard.press('ArrowRight');
      await page.waitForFunction(() => document.querySelector('#play-step')?.textContent === '1');
      assert.equal(await board.getAttribute('data-invader'), '1,0');
      await page.keyboard.press('d');
      await page.waitForFunction(() => document.querySelector('#play-step')?.textContent === '2');
      assert.equal(await board.getAttribute('data-invader'), '2,0');
      assert.match(await page.locator('#play-said').textContent(), /You played right/);
      // The invader of this game has no stay: the page says so and sends nothing.
      await page.keyboard.press(' ');
      assert.match(await page.locator('#play-said').textContent(), /cannot stay/);
      assert.equal(await page.locator('#play-step').textContent(), '2');
      // Play on until the episode ends, then the next episode starts from Enter.
      for (let i = 0; i < 30 && !(await page.locator('#play-next').isVisible()); i++) {
        const step = await page.locator('#play-step').textContent();
        const [x] = (await board.getAttribute('data-invader')).split(',').map(Number);
        await page.keyboard.press(x < 4 ? 'ArrowRight' : 'ArrowDown');
        await page.waitForFunction((s) => document.querySelector('#play-step')?.textContent !== s
          || !document.querySelector('#play-next')?.hidden, step);
      }
      assert.ok(await page.locator('#play-next').isVisible(), 'the episode ended');
      assert.match(await page.locator('#play-outcome').textContent(), /Captured|Invasion/);
      await page.locator('#play-score', { hasText: '1 finished' }).waitFor();
      await screenshot(page, 'play-done');
      await page.keyboard.press('Enter');
      await page.waitForFunction(() => document.querySelector('#play-step')?.textContent === '0'
        && document.querySelector('#play-episode')?.textContent === '2');
      assert.equal(await board.getAttribute('data-invader'), '0,0');
      await screenshot(page, 'play');
    });
  });

  test('the play page fits a phone-width screen', async () => {
    await withPage('#/play?preset=paper-2x2&seat=defender', async (page) => {
      await page.locator('#play-opponent option').first().waitFor({ state: 'attached' });
      assert.equal(await page.inputValue('#play-opponent'), 'paper-2x2/invader/minimax-q');
      await page.getByRole('button', { name: 'Take the seat' }).click();
      await page.locator('#play-board').waitFor();
      const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
      assert.ok(overflow <= 0, `no horizontal scrolling (${overflow} px too wide)`);
      const box = await page.locator('#play-board').boundingBox();
      assert.ok(box.width <= 375 && box.width > 200, `the board scales to the screen (${box.width} px)`);
      await screenshot(page, 'play-phone');
    }, { width: 375, height: 740 });
  });
});

describe('policies', () => {
  test('a policy is drawn as arrows beside the Nash policy, and a click moves the opponent', async () => {
    await withPage('#/policies?name=paper-6x6%2Finvader%2Fminimax-q', async (page) => {
      const mine = page.locator('#policy-board');
      await mine.locator('.arrow').first().waitFor();
      assert.ok(await mine.locator('.arrow').count() > 10, 'arrows in the cells');
      assert.ok(await page.locator('#nash-board .arrow').count() > 10, 'arrows on the Nash board');
      assert.equal(await mine.getAttribute('data-defender'), '0,5', 'the opponent starts at its start cell');
      const before = await mine.locator('.dist').evaluateAll((gs) => gs.map((g) => g.dataset.cell).join(' '));
      await mine.locator('rect.cell[data-x="3"][data-y="2"]').click();
      assert.equal(await mine.getAttribute('data-defender'), '3,2');
      assert.equal(await page.locator('#nash-board').getAttribute('data-defender'), '3,2');
      assert.match(await page.locator('#opponent-text').textContent(), /\(3, 2\)/);
      const after = await mine.locator('.dist').evaluateAll((gs) => gs.map((g) => g.dataset.cell).join(' '));
      assert.notEqual(after, before, 'the drawn cells follow the opponent');
      // Keyboard: focus a cell and press Enter.
      await mine.locator('rect.cell[data-x="1"][data-y="1"]').focus();
      await page.keyboard.press('Enter');
      assert.equal(await mine.getAttribute('data-defender'), '1,1');
      await page.keyboard.press('ArrowRight');
      await page.keyboard.press('ArrowDown');
      await page.keyboard.press(' ');
      assert.equal(await mine.getAttribute('data-defender'), '2,2', 'arrow keys move between cells');
      assert.equal(await mine.locator('rect.cell[tabindex="0"]').count(), 1, 'one tab stop in the grid');
      await screenshot(page, 'policies');
      await page.selectOption('#policy-select', 'paper-2x2/defender/random');
      await page.locator('#policy-boards h2', { hasText: 'paper-2x2/defender/random' }).waitFor();
      assert.match(await page.locator('#policy-facts').textContent(), /random/);
      assert.ok(await page.locator('#policy-board .arrow').count() > 0);
      assert.equal(await page.locator('#policy-board').getAttribute('data-invader'), '0,0');
    });
  });
});

describe('trainings', () => {
  test('a short training started from the form draws its learning curve', async () => {
    await withPage('#/trainings', async (page) => {
      await page.locator('#train-preset option').first().waitFor({ state: 'attached' });
      await page.selectOption('#train-preset', 'paper-2x2');
      await page.selectOption('#train-defender', 'minimax-q');
      await page.selectOption('#train-invader', 'wolf-phc');
      await page.fill('#train-iterations', '20000');
      await page.fill('#train-eval-every', '2000');
      await page.fill('#train-eval-episodes', '50');
      await page.getByRole('button', { name: 'Start training' }).click();
      await page.waitForURL(/#\/trainings\/t_/);
      await page.locator('#training-status', { hasText: 'finished' }).waitFor({ timeout: 60_000 });
      const line = page.locator('#distance-chart polyline.series');
      await line.waitFor();
      assert.equal(await line.getAttribute('data-points'), '11', 'one point per test: at 0, every 2000, and the end');
      assert.equal(await page.locator('#defender-start-chart polyline.series').count(), 2, 'one line per defender action');
      assert.equal(await page.locator('#invader-start-chart polyline.series').count(), 2);
      await page.locator('#training-policies a').first().waitFor();
      assert.deepEqual(await axe(page), [], 'axe violations on the training page');
      await screenshot(page, 'training');
      await page.goto(`${server.base}/#/trainings`);
      await page.locator('#trainings-table tbody tr[data-training]').first().waitFor();
      await screenshot(page, 'trainings');
    });
  });

  test('a training started from the form is cancelled from its page by its creator; another browser may not', async () => {
    await withPage('#/trainings', async (page) => {
      await page.locator('#train-preset option').first().waitFor({ state: 'attached' });
      await page.selectOption('#train-preset', 'paper-6x6');
      await page.selectOption('#train-defender', 'q-learning');
      await page.selectOption('#train-invader', 'q-learning');
      await page.fill('#train-iterations', '1000000000');
      await page.fill('#train-eval-every', '100000000');
      await page.fill('#train-eval-episodes', '10');
      const [createdReply] = await Promise.all([
        page.waitForResponse((r) => r.url().endsWith('/v1/trainings') && r.request().method() === 'POST'),
        page.getByRole('button', { name: 'Start training' }).click(),
      ]);
      const job = await createdReply.json();
      try {
        await page.waitForURL(/#\/trainings\/t_/);
        const kept = await page.evaluate((id) => localStorage.getItem(`territory.owner.training.${id}`), job.id);
        assert.equal(kept, job.owner_token);
        await page.locator('#training-status[data-status="running"]').waitFor({ timeout: 60_000 });
        // Another browser (no owner token): the button is off and says why.
        const other = await openPage(browser);
        try {
          await other.page.goto(`${server.base}/#/trainings/${job.id}`);
          await other.page.locator('#training-status[data-status="running"]').waitFor();
          assert.ok(await other.page.getByRole('button', { name: 'Cancel the training' }).isDisabled());
          assert.match(await other.page.locator('#training-cancel-note').textContent(), /Only its creator .* may cancel this training/);
          assert.deepEqual(await axe(other.page), [], 'axe violations on the training page, cancel refused');
          assert.deepEqual(other.errors, []);
        } finally {
          await other.close();
        }
        const statuses = await recordStatuses(page, '#training-status');
        const [reply] = await Promise.all([
          page.waitForResponse((r) => r.url().endsWith(`/v1/trainings/${job.id}/cancel`)),
          page.getByRole('button', { name: 'Cancel the training' }).click(),
        ]);
        assert.equal(reply.status(), 200);
        assert.equal(reply.request().headers().authorization, `Bearer ${job.owner_token}`);
        // Cancelling until the worker stops (cancelled already where it stopped first).
        const answered = (await reply.json()).status;
        assert.ok(['cancelling', 'cancelled'].includes(answered), answered);
        await page.locator('#training-status[data-status="cancelled"]').waitFor({ timeout: 10_000 });
        const seen = await statuses();
        assert.equal(seen.at(-1), 'cancelled');
        if (answered === 'cancelling') assert.ok(seen.includes('cancelling') && seen.indexOf('cancelling') < seen.indexOf('cancelled'), seen.join());
        assert.ok(await page.getByRole('button', { name: 'Cancel the training' }).isHidden());
        assert.match(await page.locator('#training-policies').textContent(), /none \(cancelled before it finished\)/);
        const stored = await rest(server.base, `/v1/trainings/${job.id}`);
        assert.equal(stored.status, 'cancelled');
        assert.equal(stored.defender_policy ?? null, null);
        assert.deepEqual(await axe(page), [], 'axe violations on the cancelled training page');
        await screenshot(page, 'training-cancelled');
      } finally {
        // Never leave the long job on the server's one worker.
        await rest(server.base, `/v1/trainings/${job.id}/cancel`, { method: 'POST', token: job.owner_token });
      }
    });
  });

  test('a refused training shows the API error', async () => {
    const { page, close } = await openPage(browser);
    try {
      await page.goto(`${server.base}/#/trainings`);
      await page.locator('#train-preset option').first().waitFor({ state: 'attached' });
      await page.selectOption('#train-defender', 'fixed-0.8-right');
      await page.getByRole('button', { name: 'Start training' }).click();
      const alert = page.locator('#errors .error');
      await alert.waitFor();
      assert.match(await alert.textContent(), /Starting the training: defender: .*\(invalid_learner, HTTP 422\)/);
      assert.match(page.url(), /#\/trainings$/, 'the page stays on the form');
    } finally {
      await close();
    }
  });
});

describe('tournaments', () => {
  test('a small tournament started from the form shows its standings when it finishes', async () => {
    // Fails clearly while the server has no tournaments.
    const probe = await fetch(`${server.base}/v1/tournaments`);
    assert.equal(probe.status, 200, `GET /v1/tournaments answers ${probe.status}: ${await probe.text()}`);
    await withPage('#/tournaments', async (page) => {
      await page.locator('#tour-preset option').first().waitFor({ state: 'attached' });
      await page.selectOption('#tour-preset', 'paper-6x6');
      await page.fill('#tour-episodes', '10');
      for (const name of ['nash', 'random', 'minimax-q']) await page.check(`#tour-entrant-${name}`);
      for (const name of ['wolf-phc', 'q-learning']) await page.uncheck(`#tour-entrant-${name}`);
      await page.getByRole('button', { name: 'Start tournament' }).click();
      await page.waitForURL(/#\/tournaments\/t/);
      await page.locator('#tournament-status[data-status="finished"]').waitFor({ timeout: 60_000 });
      for (const role of ['defender', 'invader']) {
        const rows = page.locator(`#standings-${role} tbody tr`);
        assert.equal(await rows.count(), 3, `three ${role}s`);
        const names = await rows.evaluateAll((trs) => trs.map((tr) => tr.dataset.entrant).sort());
        assert.deepEqual(names, ['minimax-q', 'nash', 'random']);
        assert.ok(await page.locator(`#ratings-${role} circle.dot`).count() === 3, `three ${role} ratings drawn`);
      }
      assert.equal(await page.locator('#pairwise tbody tr').count(), 3);
      assert.ok(await page.locator('#pairwise td.heat-cell[style]').count() >= 6, 'every pairing has a coloured cell');
      assert.deepEqual(await axe(page), [], 'axe violations on the tournament page');
      await screenshot(page, 'tournament');
      await page.goto(`${server.base}/#/tournaments`);
      await page.locator('#tournaments-table tbody tr[data-tournament]').first().waitFor();
      await screenshot(page, 'tournaments');
    });
  });

  test('each standings table says beside it that rows go by mean distance and ratings by wins against the Nash line', async () => {
    const created = await rest(server.base, '/v1/tournaments', {
      body: { preset: 'paper-2x2', episodes: 5, seed: 4, entrants: [{ name: 'nash', policy: 'nash' }, { name: 'random', policy: 'random' }] },
    });
    await withPage(`#/tournaments/${created.id}`, async (page) => {
      await page.locator('#tournament-status[data-status="finished"]').waitFor();
      for (const role of ['defender', 'invader']) {
        const note = page.locator(`#standings-${role}-note`);
        assert.ok(await note.isVisible(), `a visible note beside the ${role} standings`);
        const text = await note.textContent();
        assert.match(text, /ordered by mean distance/i, text);
        assert.match(text, /Bradley-Terry/, text);
        assert.match(text, /wins against the Nash line/, text);
        assert.match(text, /not distances/, text);
        assert.match(text, /orders may differ/, text);
        const table = page.locator(`#standings-${role}`);
        assert.match(await table.getAttribute('aria-describedby') || '', new RegExp(`\\bstandings-${role}-note\\b`), 'the table is described by its note');
        const header = table.locator('thead th', { hasText: 'Rating' });
        assert.equal(await header.count(), 1, 'one Rating column');
        const title = await header.getAttribute('title');
        assert.match(title || '', /Bradley-Terry/, `the Rating header's tooltip: ${title}`);
        assert.match(title || '', /wins against the Nash line/, `the Rating header's tooltip: ${title}`);
        assert.match(title || '', /not (on )?mean distance/, `the Rating header's tooltip: ${title}`);
      }
    });
  });

  test('a tournament another browser created: the cancel button says who may cancel it, the owner token cancels it', async () => {
    // A remote entrant that never connects keeps the tournament running.
    const created = await rest(server.base, '/v1/tournaments', {
      body: {
        preset: 'paper-6x6',
        episodes: 5,
        seed: 2,
        entrants: [{ name: 'nash', policy: 'nash' }, { name: 'random', policy: 'random' }, { name: 'agent', remote: true }],
      },
    });
    assert.match(created.owner_token, /^[0-9a-f]{32}$/);
    await withPage(`#/tournaments/${created.id}`, async (page) => {
      await page.locator('#tournament-status[data-status="running"], #tournament-status[data-status="pending"]').waitFor();
      await page.locator('text=(live)').waitFor();
      assert.match(await page.locator('#entrants').textContent(), /remote, not connected/);
      // This browser has no owner token for it: the button is off and says why.
      const button = page.getByRole('button', { name: 'Cancel the tournament' });
      assert.ok(await button.isDisabled());
      const note = page.locator('#tournament-cancel-note');
      assert.match(await note.textContent(), /Only its creator .* or the server\u2019s operator may cancel this tournament/);
      assert.equal(await button.getAttribute('aria-describedby'), 'tournament-cancel-note');
      assert.deepEqual(await axe(page), [], 'axe violations on the tournament page, cancel refused');
      await screenshot(page, 'tournament-not-owner');
      // The creator's browser keeps the token in its storage: with it, the button cancels.
      await page.evaluate(([id, token]) => localStorage.setItem(`territory.owner.tournament.${id}`, token), [created.id, created.owner_token]);
      await page.reload();
      await page.locator('#tournament-status[data-status="running"], #tournament-status[data-status="pending"]').waitFor();
      assert.ok(await button.isEnabled());
      assert.equal(await page.locator('#tournament-cancel-note').count(), 0);
      const statuses = await recordStatuses(page, '#tournament-status');
      const [reply] = await Promise.all([
        page.waitForResponse((r) => r.url().endsWith(`/v1/tournaments/${created.id}/cancel`)),
        button.click(),
      ]);
      assert.equal(reply.status(), 200);
      assert.equal(reply.request().headers().authorization, `Bearer ${created.owner_token}`);
      const answered = (await reply.json()).status;
      assert.ok(['cancelling', 'cancelled'].includes(answered), answered);
      await page.locator('#tournament-status[data-status="cancelled"]').waitFor({ timeout: 10_000 });
      assert.ok(await button.isHidden());
      const seen = await statuses();
      assert.equal(seen.at(-1), 'cancelled');
      if (answered === 'cancelling') assert.ok(seen.indexOf('cancelling') < seen.indexOf('cancelled'), seen.join());
      assert.equal((await rest(server.base, `/v1/tournaments/${created.id}`)).status, 'cancelled');
      await screenshot(page, 'tournament-cancelled');
    });
  });

  test('a tournament started from the form keeps its owner token; its page cancels it: cancelling, then cancelled', async () => {
    await withPage('#/tournaments', async (page) => {
      await page.locator('#tour-preset option').first().waitFor({ state: 'attached' });
      await page.selectOption('#tour-preset', 'paper-6x6');
      await page.fill('#tour-episodes', '10');
      // A learner trained long before play: the tournament stays pending meanwhile.
      await page.fill('#tour-learner-name', 'slow');
      await page.selectOption('#tour-learner-algorithm', 'q-learning');
      await page.fill('#tour-learner-iterations', '50000000');
      const [createdReply] = await Promise.all([
        page.waitForResponse((r) => r.url().endsWith('/v1/tournaments') && r.request().method() === 'POST'),
        page.getByRole('button', { name: 'Start tournament' }).click(),
      ]);
      const created = await createdReply.json();
      await page.waitForURL(/#\/tournaments\/tr_/);
      const kept = await page.evaluate((id) => localStorage.getItem(`territory.owner.tournament.${id}`), created.id);
      assert.equal(kept, created.owner_token);
      await page.locator('#tournament-status[data-status="pending"]').waitFor();
      const statuses = await recordStatuses(page, '#tournament-status');
      const [reply] = await Promise.all([
        page.waitForResponse((r) => r.url().endsWith(`/v1/tournaments/${created.id}/cancel`)),
        page.getByRole('button', { name: 'Cancel the tournament' }).click(),
      ]);
      assert.equal(reply.status(), 200);
      const answered = (await reply.json()).status;
      assert.ok(['cancelling', 'cancelled'].includes(answered), answered);
      await page.locator('#tournament-status[data-status="cancelled"]').waitFor({ timeout: 10_000 });
      const seen = await statuses();
      if (answered === 'cancelling') {
        assert.ok(seen.includes('cancelling'), seen.join());
        assert.ok(seen.indexOf('cancelling') < seen.indexOf('cancelled'), seen.join());
      }
      assert.ok(await page.getByRole('button', { name: 'Cancel the tournament' }).isHidden());
      assert.deepEqual(await axe(page), [], 'axe violations on the cancelled tournament page');
    });
  });
});
