// One training job: its learning curves as in the paper's figures (the average terminal
// distance of the tests against iterations; the start-state probabilities of each player
// against iterations, with the exact Nash probabilities for comparison; NashConv, both
// policies' exploitability summed, computed exactly by the solver at each test, from the
// start and over every start), live while it runs; the browser that started it (which
// kept the owner token) may cancel it.

import { api, follow, ownerToken, seg } from '../api.js';
import { lineChart } from '../chart.js';
import { h, num, pct, showError, when } from '../dom.js';

const FINAL = ['finished', 'failed', 'interrupted', 'cancelled'];
const RENDER_MS = 250;

function learnerText(l) {
  const params = Object.entries(l.params || {});
  return params.length ? `${l.algorithm} (${params.map(([k, v]) => `${k}=${v}`).join(', ')})` : l.algorithm;
}

/** Horizontal reference lines for a Nash start distribution: one per distinct value. */
function nashRefs(dist) {
  if (!dist) return [];
  const byValue = new Map();
  for (const [a, p] of Object.entries(dist)) {
    const key = Number(p).toFixed(3);
    if (!byValue.has(key)) byValue.set(key, []);
    byValue.get(key).push(a);
  }
  return [...byValue].map(([v, as]) => ({ y: Number(v), label: `Nash ${as.join(', ')} ${Number(v)}` }));
}

export async function render(root, [id], _query, ctx) {
  document.title = `Training ${id} · territory`;
  root.append(h('h1', {}, `Training ${id}`));
  let job;
  try {
    job = await api(`/v1/trainings/${seg(id)}`, { signal: ctx.signal });
  } catch (e) {
    if (e.name !== 'AbortError') {
      showError(e, `Loading training ${id}`);
      root.append(h('p', {}, h('a', { href: '#/trainings' }, 'Back to the trainings')));
    }
    return;
  }
  // The action names of each role come from the preset (a custom game has only indices).
  let spec = null;
  let solution = null;
  if (job.game !== 'custom') {
    try {
      spec = (await api(`/v1/presets/${seg(job.game)}`, { signal: ctx.signal })).game;
      solution = await api(`/v1/presets/${seg(job.game)}/solution`, { signal: ctx.signal });
    } catch (e) {
      if (e.name === 'AbortError') return;
      showError(e, 'Loading the game and its solution');
    }
  }

  const status = h('span', { id: 'training-status' });
  const progress = h('progress', { id: 'training-progress', max: job.iterations, value: 0, 'aria-label': 'Iterations done' });
  const progressText = h('span', { id: 'training-done' });
  const last = h('span', { id: 'training-last' });
  const results = h('dd', { id: 'training-policies' });
  const charts = h('div', { class: 'split', id: 'training-charts' });
  const starts = h('div', { class: 'split', id: 'training-start-charts' });
  const liveNote = h('span', { class: 'muted' });
  // Only its owner (the owner token its creation returned, kept by the browser that
  // started it) or the operator may cancel it.
  const token = ownerToken('training', id);
  const cancel = h('button', {
    type: 'button',
    class: 'secondary',
    id: 'training-cancel',
    disabled: !token,
    'aria-describedby': token ? null : 'training-cancel-note',
  }, 'Cancel the training');
  const cancelNote = token
    ? null
    : h('span', { class: 'muted', id: 'training-cancel-note' },
      'Only its creator (the browser that started it) or the server\u2019s operator may cancel this training.');
  const cancelRow = h('div', { class: 'form-actions' }, cancel, cancelNote);
  root.append(
    h('section', { class: 'panel' },
      h('dl', { class: 'facts' },
        h('dt', {}, 'Status'), h('dd', {}, status, ' ', liveNote),
        h('dt', {}, 'Game'), h('dd', {}, job.game),
        h('dt', {}, 'Defender'), h('dd', {}, learnerText(job.defender)),
        h('dt', {}, 'Invader'), h('dd', {}, learnerText(job.invader)),
        h('dt', {}, 'Seed'), h('dd', {}, String(job.seed)),
        h('dt', {}, 'Progress'), h('dd', {}, progress, ' ', progressText),
        h('dt', {}, 'Last test'), h('dd', {}, last),
        h('dt', {}, 'Trained policies'), results,
        h('dt', {}, 'Created'), h('dd', {}, when(job.created_at_ms))),
      cancelRow),
    charts, starts);

  // The live stream, once followed; closed when the page shows a final state.
  let stop = null;
  function endLive() {
    if (stop) stop();
    liveNote.textContent = '';
  }

  cancel.addEventListener('click', async () => {
    if (!token) return;
    cancel.disabled = true;
    try {
      // Answered at once: a running job is cancelling until its worker stops (the live
      // events then show it cancelled); a queued one is cancelled.
      const j = await api(`/v1/trainings/${seg(id)}/cancel`, { method: 'POST', token });
      show(j);
      if (FINAL.includes(j.status)) endLive();
    } catch (e) {
      showError(e, 'Cancelling the training');
      cancel.disabled = false;
    }
  });

  let policiesShown = false;
  async function showPolicies(j) {
    if (policiesShown || !j.defender_policy || !j.invader_policy) return;
    policiesShown = true;
    const links = [];
    for (const [role, pid] of [['defender', j.defender_policy], ['invader', j.invader_policy]]) {
      try {
        const { policy } = await api(`/v1/policies/${seg(pid)}`, { signal: ctx.signal });
        const other = role === 'invader' ? 'defender' : 'invader';
        links.push(h('div', {},
          `${role}: `, h('a', { href: `#/policies?name=${encodeURIComponent(policy.name)}` }, policy.name),
          ` (exploitability ${num(policy.exploitability, 4)}) · `,
          h('a', { href: `#/play?preset=${encodeURIComponent(j.game)}&seat=${other}&opponent=${encodeURIComponent(policy.name)}` }, `play against it as the ${other}`)));
      } catch (e) {
        if (e.name === 'AbortError') return;
        links.push(h('div', {}, `${role}: ${pid}`));
      }
    }
    results.replaceChildren(...links);
  }

  let shown = null;
  function show(j) {
    // A reply or an event older than what is shown does not undo a final state, nor
    // the cancelling a cancel's reply showed.
    if (shown && FINAL.includes(shown) && !FINAL.includes(j.status)) return;
    if (shown === 'cancelling' && !FINAL.includes(j.status) && j.status !== 'cancelling') return;
    shown = j.status;
    status.textContent = j.status === 'cancelling' ? 'cancelling (its worker is stopping)' : j.status;
    status.dataset.status = j.status;
    cancelRow.hidden = FINAL.includes(j.status) || j.status === 'cancelling';
    status.className = `status status-${j.status}`;
    progress.value = j.done;
    progressText.textContent = `${j.done.toLocaleString()} of ${j.iterations.toLocaleString()} iterations`;
    const c = j.curve;
    const lastPoint = c.length ? c[c.length - 1] : null;
    last.textContent = lastPoint
      ? `at ${lastPoint.iteration.toLocaleString()}: mean distance ${num(lastPoint.mean_distance)}, captures ${pct(lastPoint.capture_rate)}, invasions ${pct(lastPoint.invasion_rate)}`
      : 'none yet';
    if (lastPoint && lastPoint.nash_conv != null) {
      last.textContent += `, NashConv ${num(lastPoint.nash_conv, 4)} from the start, ${num(lastPoint.nash_conv_all_starts, 4)} over every start`;
    }
    if (j.error) last.textContent += ` — failed: ${j.error}`;
    if (!policiesShown) {
      results.textContent = j.status === 'finished' ? '…'
        : ['cancelling', 'cancelled'].includes(j.status) ? 'none (cancelled before it finished)' : 'when it finishes';
    }
    const distance = lineChart({
      title: 'Average terminal distance in tests',
      xLabel: 'iterations',
      yLabel: 'distance',
      series: [{ name: 'mean terminal distance', points: c.map((p) => [p.iteration, p.mean_distance]) }],
      yMin: 0,
    });
    distance.id = 'distance-chart';
    const outcomes = lineChart({
      title: 'Outcomes of the tests',
      xLabel: 'iterations',
      yLabel: 'fraction',
      series: [
        { name: 'capture', points: c.map((p) => [p.iteration, p.capture_rate]) },
        { name: 'invasion', points: c.map((p) => [p.iteration, p.invasion_rate]) },
        { name: 'step cap', points: c.map((p) => [p.iteration, p.truncation_rate]) },
      ],
      yMin: 0,
      yMax: 1,
    });
    outcomes.id = 'outcome-chart';
    const panels = [h('section', { class: 'panel' }, distance), h('section', { class: 'panel' }, outcomes)];
    // NashConv, computed exactly by the server's solver at each test: the sum of both
    // policies' exploitability (0 at Nash), from the game's start and over every start.
    const exact = c.filter((p) => p.nash_conv != null);
    if (exact.length) {
      const nashConv = lineChart({
        title: 'NashConv of the frozen policies (exact)',
        xLabel: 'iterations',
        yLabel: 'NashConv (discounted reward)',
        series: [
          { name: 'from the start', points: exact.map((p) => [p.iteration, p.nash_conv]) },
          { name: 'over every start', points: exact.map((p) => [p.iteration, p.nash_conv_all_starts]) },
        ],
        yMin: 0,
        refs: [{ y: 0, label: 'Nash' }],
      });
      nashConv.id = 'nashconv-chart';
      panels.push(h('section', { class: 'panel' }, nashConv));
    }
    charts.replaceChildren(...panels);
    const startCharts = [];
    for (const role of ['defender', 'invader']) {
      const key = `${role}_start`;
      if (!c.some((p) => p[key] && p[key].length)) continue;
      const n = Math.max(...c.map((p) => p[key].length));
      const names = spec ? spec[`${role}_actions`] : null;
      const series = [];
      for (let i = 0; i < n; i++) {
        series.push({
          name: names && names[i] ? names[i] : `action ${i + 1}`,
          points: c.filter((p) => p[key].length > i).map((p) => [p.iteration, p[key][i]]),
        });
      }
      const chart = lineChart({
        title: `The ${role}\u2019s policy at the start state`,
        xLabel: 'iterations',
        yLabel: 'probability',
        series,
        yMin: 0,
        yMax: 1,
        refs: nashRefs(solution && solution[`${role}_policy`]),
      });
      chart.id = `${role}-start-chart`;
      startCharts.push(h('section', { class: 'panel' }, chart));
    }
    starts.replaceChildren(...startCharts);
    if (j.status === 'finished') showPolicies(j);
  }

  show(job);
  if (FINAL.includes(job.status)) return;
  liveNote.textContent = '(live)';
  // A fast job sends a progress event every few milliseconds: the page draws the latest
  // at most every RENDER_MS (the final state at once), so that it stays responsive.
  let latest = null;
  let timer = null;
  const drawLatest = () => {
    timer = null;
    if (latest && latest.status === shown) show(latest);
    latest = null;
  };
  stop = follow(`/v1/trainings/${seg(id)}/events`, {
    progress: (j) => {
      if (FINAL.includes(j.status) || j.status !== shown) {
        latest = null;
        show(j);
      } else {
        latest = j;
        if (timer === null) timer = setTimeout(drawLatest, RENDER_MS);
      }
      if (FINAL.includes(j.status)) {
        liveNote.textContent = '';
        return true;
      }
      return false;
    },
  }, (e) => {
    liveNote.textContent = '(not live)';
    showError(e);
  });
  ctx.onCleanup(() => {
    stop();
    if (timer !== null) clearTimeout(timer);
  });
}
