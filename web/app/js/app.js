// The application: hash routes (`#/matches/{id}`, `#/policies?name=...`) mapped to pages.
// Each page renders into a fresh container and registers what must stop when the page is
// left (live streams, timers, key handlers) with `ctx.onCleanup`.

import { clearErrors, h, showError } from './dom.js';

const routes = [
  { re: /^\/?$/, nav: '', load: () => import('./pages/home.js') },
  { re: /^\/matches$/, nav: 'matches', load: () => import('./pages/matches.js') },
  { re: /^\/matches\/([^/]+)$/, nav: 'matches', load: () => import('./pages/match.js') },
  { re: /^\/tournaments$/, nav: 'tournaments', load: () => import('./pages/tournaments.js') },
  { re: /^\/tournaments\/([^/]+)$/, nav: 'tournaments', load: () => import('./pages/tournament.js') },
  { re: /^\/policies$/, nav: 'policies', load: () => import('./pages/policies.js') },
  { re: /^\/trainings$/, nav: 'trainings', load: () => import('./pages/trainings.js') },
  { re: /^\/trainings\/([^/]+)$/, nav: 'trainings', load: () => import('./pages/training.js') },
  { re: /^\/play$/, nav: 'play', load: () => import('./pages/play.js') },
];

let current = null;
let firstRender = true;

function parseHash() {
  const raw = location.hash.replace(/^#/, '');
  const [path, qs] = raw.split('?');
  return { path: decodeURIComponent(path || '/'), query: new URLSearchParams(qs || '') };
}

/** The hash of `path` with `query` (an object), e.g. `#/policies?name=a%2Fb`. */
export function href(path, query) {
  const qs = query ? new URLSearchParams(Object.entries(query).filter(([, v]) => v !== undefined && v !== null && v !== '')).toString() : '';
  return `#${path}${qs ? `?${qs}` : ''}`;
}

/** Changes the query of the current page without rendering it again. */
export function replaceQuery(query) {
  const { path } = parseHash();
  history.replaceState(null, '', href(path, query));
}

async function render() {
  const { path, query } = parseHash();
  if (current) {
    current.abort();
    current = null;
  }
  clearErrors();
  const view = document.getElementById('view');
  const cleanups = [];
  const controller = new AbortController();
  const ctx = {
    signal: controller.signal,
    onCleanup(fn) {
      if (controller.signal.aborted) fn();
      else cleanups.push(fn);
    },
    get alive() {
      return !controller.signal.aborted;
    },
  };
  current = {
    abort() {
      controller.abort();
      for (const fn of cleanups.splice(0)) {
        try {
          fn();
        } catch (e) {
          console.error(e);
        }
      }
    },
  };
  const route = routes.find((r) => r.re.test(path));
  for (const a of document.querySelectorAll('[data-nav]')) {
    if (route && a.dataset.nav === route.nav) a.setAttribute('aria-current', 'page');
    else a.removeAttribute('aria-current');
  }
  const root = h('div', { class: 'page' });
  view.replaceChildren(root);
  if (!firstRender) view.focus({ preventScroll: true });
  firstRender = false;
  if (!route) {
    document.title = 'Not found · territory';
    root.append(h('h1', {}, 'Not found'), h('p', {}, `There is no page ${path}. `, h('a', { href: '#/' }, 'Start page')));
    return;
  }
  const params = path.match(route.re).slice(1).map(decodeURIComponent);
  try {
    const page = await route.load();
    if (!ctx.alive) return;
    await page.render(root, params, query, ctx);
  } catch (e) {
    if (e && e.name === 'AbortError') return;
    if (ctx.alive) showError(e);
    console.error(e);
  }
}

function init() {
  const skip = document.getElementById('skip-link');
  if (skip) {
    // The hash holds the route: move the focus without changing it.
    skip.addEventListener('click', (ev) => {
      ev.preventDefault();
      document.getElementById('view').focus();
    });
  }
  window.addEventListener('hashchange', render);
  render();
}

// A module script runs once the document is parsed, before DOMContentLoaded.
if (document.readyState === 'loading') window.addEventListener('DOMContentLoaded', init);
else init();
