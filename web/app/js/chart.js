// Line charts as SVG (the learning curves): axes with round ticks, one polyline per
// series, a legend, optional horizontal reference lines.

import { s, h } from './dom.js';

/** About `count` round tick values covering [lo, hi]. */
export function ticks(lo, hi, count = 5) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((st) => st >= raw) || raw;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Number(v.toPrecision(12)));
  return out;
}

function short(v) {
  const a = Math.abs(v);
  if (a >= 1e6) return `${(v / 1e6).toPrecision(3).replace(/\.?0+$/, '')}M`;
  if (a >= 1e3) return `${(v / 1e3).toPrecision(3).replace(/\.?0+$/, '')}k`;
  return String(Number(v.toPrecision(3)));
}

/**
 * A line chart.
 * @param {{title: string, xLabel: string, yLabel: string,
 *          series: {name: string, points: number[][], cls?: string}[],
 *          yMin?: number, yMax?: number, refs?: {y: number, label: string}[]}} spec
 */
export function lineChart(spec) {
  const W = 480;
  const H = 260;
  const m = { l: 48, r: 12, t: 12, b: 40 };
  const all = spec.series.flatMap((se) => se.points);
  const xs = all.map((p) => p[0]);
  const ys = all.map((p) => p[1]).concat((spec.refs || []).map((r) => r.y));
  let x0 = xs.length ? Math.min(...xs) : 0;
  let x1 = xs.length ? Math.max(...xs) : 1;
  if (x1 === x0) x1 = x0 + 1;
  let y0 = spec.yMin ?? (ys.length ? Math.min(0, ...ys) : 0);
  let y1 = spec.yMax ?? (ys.length ? Math.max(...ys) : 1);
  if (y1 <= y0) y1 = y0 + 1;
  const px = (x) => m.l + ((x - x0) / (x1 - x0)) * (W - m.l - m.r);
  const py = (y) => H - m.b - ((y - y0) / (y1 - y0)) * (H - m.t - m.b);

  const svg = s('svg', { class: 'chart', viewBox: `0 0 ${W} ${H}`, role: 'img', 'aria-label': spec.title });
  const axes = s('g', { class: 'axes' });
  for (const t of ticks(y0, y1)) {
    axes.append(
      s('line', { class: 'grid', x1: m.l, x2: W - m.r, y1: py(t), y2: py(t) }),
      s('text', { x: m.l - 4, y: py(t) + 3, 'text-anchor': 'end' }, short(t)),
    );
  }
  for (const t of ticks(x0, x1, 5)) {
    axes.append(
      s('line', { class: 'tick', x1: px(t), x2: px(t), y1: H - m.b, y2: H - m.b + 4 }),
      s('text', { x: px(t), y: H - m.b + 14, 'text-anchor': 'middle' }, short(t)),
    );
  }
  axes.append(
    s('line', { class: 'axis', x1: m.l, x2: W - m.r, y1: H - m.b, y2: H - m.b }),
    s('line', { class: 'axis', x1: m.l, x2: m.l, y1: m.t, y2: H - m.b }),
    s('text', { class: 'label', x: (m.l + W - m.r) / 2, y: H - 6, 'text-anchor': 'middle' }, spec.xLabel),
    s('text', { class: 'label', x: 12, y: (m.t + H - m.b) / 2, 'text-anchor': 'middle', transform: `rotate(-90 12 ${(m.t + H - m.b) / 2})` }, spec.yLabel),
  );
  svg.append(axes);
  for (const r of spec.refs || []) {
    svg.append(
      s('line', { class: 'ref', x1: m.l, x2: W - m.r, y1: py(r.y), y2: py(r.y) }),
      s('text', { class: 'ref-label', x: W - m.r - 2, y: py(r.y) - 3, 'text-anchor': 'end' }, r.label),
    );
  }
  spec.series.forEach((se, i) => {
    const cls = `series s${i} ${se.cls || ''}`;
    if (se.points.length === 1) {
      const [x, y] = se.points[0];
      svg.append(s('circle', { class: cls, cx: px(x), cy: py(y), r: 2.5 }));
    } else if (se.points.length > 1) {
      svg.append(s('polyline', { class: cls, points: se.points.map(([x, y]) => `${px(x).toFixed(1)},${py(y).toFixed(1)}`).join(' '), dataset: { points: String(se.points.length) } }));
    }
  });
  const legend = h(
    'ul',
    { class: 'legend' },
    spec.series.map((se, i) => h('li', {}, h('span', { class: `swatch s${i}`, 'aria-hidden': 'true' }), se.name)),
  );
  // The numbers behind the lines, for those who do not see the chart.
  const xsAll = [...new Set(all.map((p) => p[0]))].sort((a, b) => a - b);
  const lookup = spec.series.map((se) => new Map(se.points.map((p) => [p[0], p[1]])));
  const data = h('details', { class: 'chart-data' },
    h('summary', {}, 'Data'),
    h('div', { class: 'table-wrap' },
      h('table', { class: 'data' },
        h('thead', {}, h('tr', {}, h('th', { scope: 'col', class: 'num' }, spec.xLabel), spec.series.map((se) => h('th', { scope: 'col', class: 'num' }, se.name)))),
        h('tbody', {}, xsAll.map((x) => h('tr', {},
          h('td', { class: 'num' }, x.toLocaleString()),
          lookup.map((m) => h('td', { class: 'num' }, m.has(x) ? Number(m.get(x)).toFixed(3) : '–'))))))));
  return h('figure', { class: 'chart-box' }, h('figcaption', {}, spec.title), svg, legend, data);
}
