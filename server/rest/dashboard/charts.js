// The dashboard's charts, on Chart.js 3 (Debian's libjs-chart.js, served by dolsimd as
// /ui/chart.min.js). Chart.js has no box-plot or heat-map type: both are its floating bars
// (a bar whose value is [from, to]) with grouped: false, so they are drawn, scaled, hit-tested and
// given tooltips by the library. Line charts zoom on x with the wheel and pan by dragging.
'use strict';

const DolCharts = (() => {
  Chart.defaults.animation = false;  // many charts redrawn while data streams in
  Chart.defaults.maintainAspectRatio = false;
  Chart.defaults.font.size = 12;

  const PALETTE = ['#2f6fdb', '#e8743b', '#19a979', '#945ecf', '#ed4a7b', '#13a4b4', '#6c8893',
                   '#bf399e', '#8a6d00', '#4b6b2f'];
  const color = (i) => PALETTE[i % PALETTE.length];
  const alpha = (hex, a) => {
    const n = parseInt(hex.slice(1), 16);
    return `rgba(${n >> 16}, ${(n >> 8) & 255}, ${n & 255}, ${a})`;
  };
  // The colour at `a` of the way from white: opaque, so a whisker behind a box does not show.
  const tint = (hex, a) => {
    const n = parseInt(hex.slice(1), 16);
    const mix = (v) => Math.round(255 - a * (255 - v));
    return `rgb(${mix(n >> 16)}, ${mix((n >> 8) & 255)}, ${mix(n & 255)})`;
  };

  // Linear interpolation between order statistics (R's type 7, numpy's default).
  function quantile(sorted, q) {
    if (!sorted.length) return NaN;
    const h = (sorted.length - 1) * q;
    const lo = Math.floor(h);
    const hi = Math.ceil(h);
    return sorted[lo] + (h - lo) * (sorted[hi] - sorted[lo]);
  }

  // Tukey's box: quartiles, whiskers to the furthest value within 1.5 IQR, the rest outliers.
  function boxStats(values) {
    const s = values.filter(Number.isFinite).sort((a, b) => a - b);
    if (!s.length) return null;
    const q1 = quantile(s, 0.25);
    const med = quantile(s, 0.5);
    const q3 = quantile(s, 0.75);
    const iqr = q3 - q1;
    const inLo = s.find((v) => v >= q1 - 1.5 * iqr);
    const inHi = [...s].reverse().find((v) => v <= q3 + 1.5 * iqr);
    return { n: s.length, q1, med, q3, lo: inLo, hi: inHi,
             outliers: s.filter((v) => v < inLo || v > inHi) };
  }

  function destroyOn(canvas) {
    const old = Chart.getChart(canvas);
    if (old) old.destroy();
  }

  // Box plots of groups[i] (arrays of numbers) at labels[i], coloured by colorIndex[i].
  // Updates the chart in place when one exists on the canvas.
  function boxPlot(canvas, { labels, groups, colorIndex, yTitle, xTitle, extraDatasets = [] }) {
    const stats = groups.map(boxStats);
    const colors = labels.map((_, i) => color(colorIndex ? colorIndex[i] : 0));
    const outliers = [];
    stats.forEach((s, i) => s && s.outliers.forEach((v) => outliers.push({ x: labels[i], y: v })));
    const datasets = [
      { type: 'bar', label: 'whiskers', data: stats.map((s) => (s ? [s.lo, s.hi] : null)),
        backgroundColor: '#444', barPercentage: 0.025, categoryPercentage: 1, grouped: false,
        order: 3 },
      { type: 'bar', label: 'quartiles', data: stats.map((s) => (s ? [s.q1, s.q3] : null)),
        backgroundColor: colors.map((c) => tint(c, 0.35)), borderColor: colors, borderWidth: 1.5,
        barPercentage: 0.55, categoryPercentage: 1, grouped: false, order: 2 },
      { type: 'line', label: 'median', data: stats.map((s) => (s ? s.med : null)), showLine: false,
        pointStyle: 'line', borderColor: '#111', borderWidth: 2.5, order: 1,
        pointRadius: (ctx) => {
          const x = ctx.chart.scales.x;
          return x ? Math.max(4, 0.27 * x.width / Math.max(1, labels.length)) : 10;
        } },
      { type: 'line', label: 'outliers', data: outliers, showLine: false, pointRadius: 2.5,
        pointStyle: 'circle', borderColor: '#444', backgroundColor: '#fff', order: 0 },
      ...extraDatasets,
    ];
    const tooltip = {
      callbacks: {
        label: (item) => {
          const s = stats[item.dataIndex];
          if (item.dataset.label === 'outliers') return `outlier ${fmt(item.parsed.y)}`;
          if (!s || !['quartiles', 'median', 'whiskers'].includes(item.dataset.label)) {
            return `${item.dataset.label}: ${fmt(item.parsed.y)}`;
          }
          return `n=${s.n} median ${fmt(s.med)}  IQR [${fmt(s.q1)}, ${fmt(s.q3)}]  whiskers [${fmt(s.lo)}, ${fmt(s.hi)}]`;
        },
      },
      filter: (item) => item.dataset.label !== 'whiskers',
    };
    let chart = Chart.getChart(canvas);
    if (chart && chart.$kind === 'box' && chart.data.labels.length === labels.length) {
      chart.data.labels = labels;
      chart.data.datasets = datasets;
      chart.options.plugins.tooltip = tooltip;
      chart.$stats = stats;
      chart.update('none');
      return chart;
    }
    destroyOn(canvas);
    chart = new Chart(canvas, {
      data: { labels, datasets },
      options: {
        plugins: { legend: { display: extraDatasets.length > 0,
                             labels: { filter: (l) => l.datasetIndex >= 4 } },
                   tooltip },
        scales: { x: { title: { display: !!xTitle, text: xTitle }, ticks: { autoSkip: false, maxRotation: 60 } },
                  y: { title: { display: !!yTitle, text: yTitle } } },
      },
    });
    chart.$kind = 'box';
    chart.$stats = stats;
    return chart;
  }

  // Sequential colour scale (viridis, five stops) for a share in [0, 1]; white for nothing.
  const VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  function heatColor(share) {
    if (!(share > 0)) return '#f7f8fb';
    const x = Math.min(1, share) * (VIRIDIS.length - 1);
    const i = Math.min(VIRIDIS.length - 2, Math.floor(x));
    const f = x - i;
    const c = VIRIDIS[i].map((v, k) => Math.round(v + f * (VIRIDIS[i + 1][k] - v)));
    return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
  }

  // A heat map of counts[t][v] over time bins (x, timeEdges) and value bins (y, valueEdges):
  // one floating-bar dataset per value bin. `selected` (a time-bin index) is outlined.
  function heatMap(canvas, { timeEdges, valueEdges, counts, xTitle, yTitle, selected = -1, valueFmt = fmt }) {
    destroyOn(canvas);
    const max = Math.max(1, ...counts.map((row) => Math.max(0, ...row)));
    const labels = timeEdges.slice(0, -1).map((t) => fmtTime(t));
    const datasets = valueEdges.slice(0, -1).map((lo, v) => ({
      label: `${valueFmt(lo)}–${valueFmt(valueEdges[v + 1])}`,
      data: counts.map(() => [lo, valueEdges[v + 1]]),
      backgroundColor: counts.map((row) => heatColor((row[v] || 0) / max)),
      counts: counts.map((row) => row[v] || 0),
      barPercentage: 1, categoryPercentage: 1, grouped: false, borderWidth: 0,
    }));
    const outline = {
      id: 'selectedBin',
      afterDatasetsDraw(chart) {
        const t = chart.$selected;
        if (t == null || t < 0) return;
        const meta = chart.getDatasetMeta(0);
        const bar = meta.data[t];
        if (!bar) return;
        const { ctx, chartArea } = chart;
        ctx.save();
        ctx.strokeStyle = '#e8743b';
        ctx.lineWidth = 2;
        ctx.strokeRect(bar.x - bar.width / 2, chartArea.top, bar.width, chartArea.bottom - chartArea.top);
        ctx.restore();
      },
    };
    const chart = new Chart(canvas, {
      type: 'bar',
      data: { labels, datasets },
      plugins: [outline],
      options: {
        plugins: {
          legend: { display: false },
          tooltip: { callbacks: {
            title: (items) => items.length ? `t ${labels[items[0].dataIndex]} s` : '',
            label: (item) => `${item.dataset.label}: ${item.dataset.counts[item.dataIndex]}`,
          } },
        },
        scales: {
          x: { title: { display: true, text: xTitle }, grid: { display: false } },
          y: { min: valueEdges[0], max: valueEdges[valueEdges.length - 1],
               title: { display: true, text: yTitle }, grid: { display: false } },
        },
      },
    });
    chart.$kind = 'heat';
    chart.$selected = selected;
    chart.$max = max;
    return chart;
  }

  function selectBin(chart, t) {
    chart.$selected = t;
    chart.draw();
  }

  // Wheel: zoom x around the cursor; drag: pan; double click: back to [min, max].
  function attachZoom(chart, min, max) {
    const canvas = chart.canvas;
    const x = () => chart.options.scales.x;
    const range = () => [x().min ?? min, x().max ?? max];
    const set = (lo, hi) => {
      const span = Math.max((max - min) / 1e4, hi - lo);
      lo = Math.max(min, Math.min(lo, max - span));
      x().min = lo;
      x().max = Math.min(max, lo + span);
      chart.update('none');
    };
    chart.$zoom = { reset: () => set(min, max), set, range };
    canvas.addEventListener('wheel', (e) => {
      e.preventDefault();
      const scale = chart.scales.x;
      const at = scale.getValueForPixel(e.offsetX);
      const [lo, hi] = range();
      const f = e.deltaY < 0 ? 0.8 : 1.25;
      set(at - (at - lo) * f, at + (hi - at) * f);
    }, { passive: false });
    let drag = null;
    canvas.addEventListener('mousedown', (e) => { drag = { px: e.offsetX, r: range() }; });
    window.addEventListener('mouseup', () => { drag = null; });
    canvas.addEventListener('mousemove', (e) => {
      if (!drag) return;
      const scale = chart.scales.x;
      const per = (drag.r[1] - drag.r[0]) / Math.max(1, scale.width);
      const d = (drag.px - e.offsetX) * per;
      set(drag.r[0] + d, drag.r[1] + d);
    });
    canvas.addEventListener('dblclick', () => set(min, max));
    return chart;
  }

  function fmt(v) {
    if (v == null || !Number.isFinite(v)) return '–';
    const a = Math.abs(v);
    if (a !== 0 && (a < 1e-3 || a >= 1e5)) return v.toExponential(2);
    return Number(v.toPrecision(4)).toString();
  }
  function fmtTime(s) { return Number.isInteger(s) ? String(s) : s.toFixed(1); }

  return { boxPlot, boxStats, heatMap, selectBin, attachZoom, color, alpha, fmt, quantile, heatColor };
})();
