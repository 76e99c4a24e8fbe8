// The tutorial's tournament in a real browser: clients/TUTORIAL.md's Python, run by the
// Python client against a fresh server, creates a tournament and prints its page; the
// page opens, finished, with the tutorial's three entrants in both roles and the exact
// exploitability of its uploaded tables.
//
// Needs the Python client's environment (clients/python/.venv, which
// `bash clients/python/ci.sh` makes and .ci/run makes before these tests), or
// TERRITORY_PYTHON naming a Python with territory_client installed.

import assert from 'node:assert/strict';
import { execFile, spawn } from 'node:child_process';
import { existsSync, mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { after, before, test } from 'node:test';
import { promisify } from 'node:util';
import { REPO, launchBrowser, openPage, rest, screenshot, serverBinary } from './harness.js';

const PYTHON = process.env.TERRITORY_PYTHON || join(REPO, 'clients', 'python', '.venv', 'bin', 'python');
const RUNNER = join(REPO, 'clients', 'python', 'scripts', 'run_tutorial.py');

let server;
let browser;

/** `territory serve` on free ports with a fresh database; both addresses once it listens. */
async function serve() {
  const dir = mkdtempSync(join(tmpdir(), 'territory-e2e-tutorial-'));
  const child = spawn(serverBinary(), ['serve', '--http', '127.0.0.1:0', '--grpc', '127.0.0.1:0', '--db', `sqlite://${join(dir, 'e2e.db')}`], {
    stdio: ['ignore', 'ignore', 'pipe'],
    env: { ...process.env, NO_COLOR: '1' },
  });
  const exited = new Promise((r) => child.once('exit', r));
  const { http, grpc } = await new Promise((resolve, reject) => {
    let buffered = '';
    const timer = setTimeout(() => reject(new Error('the server did not report listening within 180 s')), 180_000);
    child.stderr.on('data', (chunk) => {
      buffered += chunk.toString();
      // eslint-disable-next-line no-control-regex
      const m = buffered.replace(/\x1b\[[0-9;]*m/g, '').match(/listening http=(\S+) grpc=(\S+)/);
      if (m) {
        clearTimeout(timer);
        resolve({ http: m[1], grpc: m[2] });
      }
    });
    child.once('exit', (code) => {
      clearTimeout(timer);
      reject(new Error(`the server exited (${code}) before listening`));
    });
  });
  return {
    base: `http://${http}`,
    grpc,
    async stop() {
      if (child.exitCode === null && child.signalCode === null) {
        child.kill('SIGTERM');
        const timer = setTimeout(() => child.kill('SIGKILL'), 10_000);
        await exited;
        clearTimeout(timer);
      }
      rmSync(dir, { recursive: true, force: true });
    },
  };
}

before(async () => {
  server = await serve();
  browser = await launchBrowser();
});

after(async () => {
  if (browser) await browser.close();
  if (server) await server.stop();
});

test("the tutorial's tournament page shows its entrants, finished", { timeout: 300_000 }, async () => {
  assert.ok(existsSync(PYTHON), `no Python client at ${PYTHON}: run bash clients/python/ci.sh first, or set TERRITORY_PYTHON`);
  const { stdout } = await promisify(execFile)(PYTHON, [RUNNER, '--rest', server.base, '--grpc', server.grpc], {
    timeout: 240_000,
  });
  const lines = stdout.trim().split('\n');
  const m = lines.at(-1).match(/^the tournament's page: (\S+)$/);
  assert.ok(m, `the tutorial printed no page:\n${stdout}`);
  const url = new URL(m[1]);
  assert.equal(url.origin, server.base);
  const id = url.hash.match(/^#\/tournaments\/(tr_\w+)$/)?.[1];
  assert.ok(id, url.href);
  const tournament = await rest(server.base, `/v1/tournaments/${id}`);
  const qTable = tournament.entrants.find((e) => e.name === 'q-table');

  const { page, errors, close } = await openPage(browser);
  try {
    await page.goto(url.href);
    await page.locator('#tournament-status[data-status="finished"]').waitFor({ timeout: 60_000 });
    for (const role of ['defender', 'invader']) {
      const rows = page.locator(`#standings-${role} tbody tr`);
      const names = await rows.evaluateAll((trs) => trs.map((tr) => tr.dataset.entrant).sort());
      assert.deepEqual(names, ['greedy', 'minimax-q', 'q-table'], `${role} standings`);
      // The exploitability the server computed for the uploaded table, on the page.
      const shown = await page.locator(`#standings-${role} tbody tr[data-entrant="q-table"] td.exploit`).textContent();
      const exact = tournament.standings[role].find((s) => s.name === 'q-table').exploitability;
      assert.equal(Number(shown), Number(exact.toFixed(3)), `${role} exploitability shown ${shown}, exact ${exact}`);
    }
    assert.equal(await page.locator('#pairwise tbody tr').count(), 3);
    assert.ok(qTable && qTable.defender && qTable.invader, 'the q-table entrant names its two uploaded policies');
    await screenshot(page, 'tutorial-tournament');
    assert.deepEqual(errors, [], 'no script errors on the page');
  } finally {
    await close();
  }
});
