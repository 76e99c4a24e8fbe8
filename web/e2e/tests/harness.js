// What the browser tests share: the real server on free ports with a fresh database,
// Chromium driven by playwright-core, REST helpers, screenshots under artifacts/.

import { spawn, execFileSync } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, rmSync, createWriteStream } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = dirname(fileURLToPath(import.meta.url));
export const REPO = resolve(here, '..', '..', '..');
export const ARTIFACTS = resolve(here, '..', 'artifacts');

/** The server binary: TERRITORY_BIN, else the repository's release build. */
export function serverBinary() {
  const bin = process.env.TERRITORY_BIN || join(REPO, 'target', 'release', 'territory');
  if (!existsSync(bin)) {
    throw new Error(`no server binary at ${bin}: build it (cargo build --release) or set TERRITORY_BIN`);
  }
  return bin;
}

/** Chromium: CHROMIUM_PATH, else the first of the usual Debian names on PATH. */
export function chromiumPath() {
  if (process.env.CHROMIUM_PATH) return process.env.CHROMIUM_PATH;
  for (const name of ['chromium', 'chromium-browser', 'google-chrome']) {
    try {
      const p = execFileSync('sh', ['-c', `command -v ${name}`], { encoding: 'utf8' }).trim();
      if (p) return p;
    } catch {
      // not this one
    }
  }
  throw new Error('no Chromium found: apt-get install -y chromium, or set CHROMIUM_PATH');
}

/**
 * Starts `territory serve` on ports the system picks, with a database in a new temporary
 * folder, and resolves once it logs `listening http=...`.
 */
export async function startServer() {
  mkdirSync(ARTIFACTS, { recursive: true });
  const dir = mkdtempSync(join(tmpdir(), 'territory-e2e-'));
  const db = `sqlite://${join(dir, 'e2e.db')}`;
  const log = createWriteStream(join(ARTIFACTS, 'server.log'));
  const child = spawn(serverBinary(), ['serve', '--http', '127.0.0.1:0', '--grpc', '127.0.0.1:0', '--db', db], {
    stdio: ['ignore', 'pipe', 'pipe'],
    env: { ...process.env, NO_COLOR: '1', RUST_LOG: process.env.RUST_LOG || 'info' },
  });
  child.stdout.pipe(log, { end: false });
  const base = await new Promise((resolvePromise, reject) => {
    let buffered = '';
    const timer = setTimeout(() => reject(new Error('the server did not report listening within 180 s (see artifacts/server.log)')), 180_000);
    child.stderr.on('data', (chunk) => {
      log.write(chunk);
      buffered += chunk.toString();
      // eslint-disable-next-line no-control-regex
      const m = buffered.replace(/\x1b\[[0-9;]*m/g, '').match(/listening http=(\S+)/);
      if (m) {
        clearTimeout(timer);
        resolvePromise(`http://${m[1]}`);
      }
    });
    child.on('exit', (code, signal) => {
      clearTimeout(timer);
      reject(new Error(`the server exited (code ${code}, signal ${signal}) before listening (see artifacts/server.log)`));
    });
  });
  return {
    base,
    async stop() {
      if (child.exitCode === null && child.signalCode === null) {
        const exited = new Promise((r) => child.once('exit', r));
        child.kill('SIGTERM');
        const timer = setTimeout(() => child.kill('SIGKILL'), 10_000);
        await exited;
        clearTimeout(timer);
      }
      log.end();
      rmSync(dir, { recursive: true, force: true });
    },
  };
}

/** Headless Chromium (no sandbox: CI runs as root). */
export async function launchBrowser() {
  return chromium.launch({
    executablePath: chromiumPath(),
    headless: true,
    args: ['--no-sandbox', '--disable-dev-shm-usage', '--disable-gpu'],
  });
}

/** A REST call to the server; throws with the API's error body on failure. */
export async function rest(base, path, { method, body, token } = {}) {
  const headers = {};
  if (body !== undefined) headers['content-type'] = 'application/json';
  if (token) headers.authorization = `Bearer ${token}`;
  const res = await fetch(base + path, {
    method: method || (body !== undefined ? 'POST' : 'GET'),
    headers,
    body: body !== undefined ? JSON.stringify(body) : undefined,
  });
  const text = await res.text();
  const data = text ? JSON.parse(text) : null;
  if (!res.ok) {
    const err = new Error(`${method || 'GET'} ${path}: HTTP ${res.status} ${text}`);
    err.status = res.status;
    err.body = data;
    throw err;
  }
  return data;
}

/** Saves a full-page screenshot as artifacts/NAME.png. */
export async function screenshot(page, name) {
  mkdirSync(ARTIFACTS, { recursive: true });
  await page.screenshot({ path: join(ARTIFACTS, `${name}.png`), fullPage: true });
}

/**
 * A new page at `width` x `height` that records uncaught script errors in `errors`
 * (a test asserts there are none).
 */
export async function openPage(browser, { width = 1200, height = 900 } = {}) {
  const context = await browser.newContext({ viewport: { width, height } });
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  page.on('console', (msg) => {
    // A refused request is logged by the browser itself; the pages show the API's error.
    if (msg.type() === 'error' && !msg.text().startsWith('Failed to load resource')) errors.push(`console: ${msg.text()}`);
  });
  return { page, errors, close: () => context.close() };
}

/** axe-core's serious and critical violations on the page, one line each. */
export async function axe(page) {
  await page.addScriptTag({ path: join(dirname(fileURLToPath(import.meta.resolve('axe-core'))), 'axe.min.js') });
  const result = await page.evaluate(() => window.axe.run(document, { resultTypes: ['violations'] }));
  return result.violations
    .filter((v) => v.impact === 'serious' || v.impact === 'critical')
    .map((v) => `${v.id}: ${v.help} (${v.nodes.map((n) => n.target.join(' ')).slice(0, 3).join('; ')})`);
}
