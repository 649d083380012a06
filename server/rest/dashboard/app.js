// The dolsim dashboard: a single-page app on dolsimd's public REST API (/v1, same origin).
// Pages (hash routes): #/ experiments, #/experiments/ID, #/runs/ID, #/submit.
// Live data: the list polls ListExperiments; the experiment page reads the WatchExperiment stream
// (NDJSON over REST) and refreshes its data when runs finish. Per-run data for the box plots is
// fetched a few requests at a time and the charts are redrawn at most a few times a second, so a
// 2,000-run experiment never blocks the tab.
'use strict';

const TIME_POLICIES = new Set(['ALLIANCE', 'LI']);  // T_l rules (Ch. 5)
const TERMINAL = new Set(['SUCCEEDED', 'FAILED', 'CANCELLED']);
const STATES = ['QUEUED', 'RUNNING', 'SUCCEEDED', 'FAILED', 'CANCELLED'];
// The thesis's fits of Eq. 4.5 (clients/cli/thesis_values.h): [value, lower, upper].
const THESIS_FITS = {
  'Table 4.4 (s-bots)': {
    VARIABLE_DELTA: { alpha: [0.65, 0.63, 0.66], beta: [0.78, 0.76, 0.81], gamma: [0.33, 0.30, 0.36] },
    ALWAYS_OUT: { alpha: [0.97, 0.95, 0.98], beta: [0.95, 0.93, 0.98], gamma: [0.85, 0.79, 0.92] },
  },
  'Table 5.5 (MindS-bots)': {
    VARIABLE_DELTA: { alpha: [0.70, 0.66, 0.74], beta: [0.58, 0.52, 0.63], gamma: [0.16, 0.13, 0.20] },
    ALLIANCE: { alpha: [0.60, 0.55, 0.65], beta: [0.52, 0.46, 0.58], gamma: [0.13, 0.01, 0.16] },
    LI: { alpha: [0.69, 0.65, 0.72], beta: [0.55, 0.50, 0.60], gamma: [0.15, 0.13, 0.19] },
  },
};
const fmt = DolCharts.fmt;

// ---- the REST client -------------------------------------------------------------------------

class ApiError extends Error {
  constructor(status, body) {
    super(body && body.message ? body.message : `HTTP ${status}`);
    this.status = status;
    this.code = body && body.status;
  }
}

// Every call goes through here: same origin, JSON, and the bearer token of this tab if one is set
// (sessionStorage 'dolsim.token'), for servers that require authentication.
function authHeaders() {
  const token = sessionStorage.getItem('dolsim.token');
  return token ? { Authorization: `Bearer ${token}` } : {};
}

async function api(path, { method = 'GET', body, rawBody, signal, accept = 'application/json' } = {}) {
  const headers = { Accept: accept, ...authHeaders() };
  const init = { method, headers, signal, credentials: 'same-origin' };
  if (body !== undefined || rawBody !== undefined) {
    headers['Content-Type'] = 'application/json';
    init.body = rawBody !== undefined ? rawBody : JSON.stringify(body);
  }
  const res = await fetch(path, init);
  const text = await res.text();
  if (!res.ok) {
    let parsed = null;
    try { parsed = JSON.parse(text); } catch (e) { /* not JSON */ }
    throw new ApiError(res.status, parsed || { message: text || res.statusText });
  }
  return accept === 'application/json' ? (text ? JSON.parse(text) : {}) : text;
}

// A server stream (NDJSON: one message a line); onMessage for each; resolves at the end.
async function stream(path, onMessage, signal) {
  const res = await fetch(path, { headers: { Accept: 'application/x-ndjson', ...authHeaders() }, signal });
  if (!res.ok) {
    let parsed = null;
    try { parsed = JSON.parse(await res.text()); } catch (e) { /* not JSON */ }
    throw new ApiError(res.status, parsed);
  }
  const reader = res.body.getReader();
  const decoder = new TextDecoder();
  let buf = '';
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buf += decoder.decode(value, { stream: true });
    let nl;
    while ((nl = buf.indexOf('\n')) >= 0) {
      const line = buf.slice(0, nl).trim();
      buf = buf.slice(nl + 1);
      if (!line) continue;
      const msg = JSON.parse(line);
      if (msg.error) throw new ApiError(500, msg.error);
      onMessage(msg);
    }
  }
}

// Runs `work(item)` over items, `limit` at a time.
async function pool(items, limit, work, signal) {
  let next = 0;
  const worker = async () => {
    while (next < items.length && !(signal && signal.aborted)) {
      const item = items[next++];
      await work(item);
    }
  };
  await Promise.all(Array.from({ length: Math.min(limit, items.length) }, worker));
}

async function allPages(path, key, pageSize, signal) {
  const out = [];
  let token = '';
  do {
    const sep = path.includes('?') ? '&' : '?';
    const page = await api(`${path}${sep}pageSize=${pageSize}${token ? `&pageToken=${encodeURIComponent(token)}` : ''}`, { signal });
    out.push(...(page[key] || []));
    token = page.nextPageToken || '';
  } while (token);
  return out;
}

// ---- small DOM helpers -----------------------------------------------------------------------

function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v == null || v === false) continue;
    if (k === 'class') el.className = v;
    else if (k.startsWith('on')) el.addEventListener(k.slice(2), v);
    else if (k === 'text') el.textContent = v;
    else if (k === 'style') el.style.cssText = v;  // CSSOM: allowed by the page's CSP
    else el.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children.flat(Infinity)) {
    if (c == null || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}
const $ = (sel, root = document) => root.querySelector(sel);
// Replaces el's children, flattening arrays and skipping null and false as h() does.
function fill(el, ...children) {
  el.replaceChildren(...children.flat(Infinity).filter((c) => c != null && c !== false));
}
const stateBadge = (s) => h('span', { class: `state state-${s}`, 'data-state': s }, s);
// A cancelled experiment's progress is what had finished, not the server's 1.0.
function shownProgress(e) {
  if (e.state !== 'CANCELLED' || !e.runsTotal) return e.progress || 0;
  return (e.runsSucceeded + e.runsFailed) / e.runsTotal;
}
function progressText(e) {
  if (e.state === 'CANCELLED') return `cancelled after ${e.runsSucceeded + e.runsFailed} of ${e.runsTotal} runs`;
  return `${(100 * (e.progress || 0)).toFixed(1)} %`;
}
// A QUEUED experiment's position in the server's queue (queuePosition: the runs its fair order
// claims before the experiment's first; an int64, so a string in JSON), or ''.
function queueText(e) {
  if (e.state !== 'QUEUED' || e.queuePosition == null) return '';
  const n = Number(e.queuePosition);
  return n === 0 ? 'next in the queue' : `${n} run${n === 1 ? '' : 's'} ahead in the queue`;
}
function progressBar(p, state) {
  const pct = Math.max(0, Math.min(100, 100 * (p || 0)));
  return h('span', { class: `progress${state === 'SUCCEEDED' ? ' done' : state === 'CANCELLED' ? ' cancelled' : ''}` },
           h('span', { style: `width:${pct.toFixed(1)}%` }));
}
function fmtDuration(s) {
  if (!Number.isFinite(s) || s < 0) return '';
  s = Math.round(s);
  if (s < 60) return `${s} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${s % 60} s`;
  return `${Math.floor(s / 3600)} h ${Math.floor((s % 3600) / 60)} min`;
}
const DATE_FORMAT = new Intl.DateTimeFormat(undefined, { dateStyle: 'medium', timeStyle: 'medium' });
const fmtDate = (ms) => (Number(ms) ? DATE_FORMAT.format(new Date(Number(ms))) : '');
const pct = (x) => (Number.isFinite(x) ? `${(100 * x).toFixed(1)} %` : '–');
function canvasBox(id, cls = '') {
  return h('div', { class: `chart ${cls}` }, h('canvas', { id }));
}
function cellLabel(c) {
  return `${shortPolicy(c.policy)} G=${c.groupSize} D=${c.density}${levelsLabel(c)}`;
}

// ---- sweeps (ExperimentSpec.factors): a cell is also one level of every factor ----
// A level's key, equal for the spec's value and a run's FactorLevel: numbers and bools by number
// (JSON omits a number of 0), enum values by name.
function specLevelKey(v) {
  return typeof v === 'string' ? v : String(typeof v === 'boolean' ? (v ? 1 : 0) : Number(v));
}
function runLevelKey(l) {
  const v = l.value || '';
  return v === 'true' || v === 'false' || (v !== '' && !Number.isNaN(Number(v))) ? String(l.number || 0) : v;
}
// Every combination of the spec's factor levels ([[]] without factors), the last factor fastest;
// each level { path, text (for requests), key, short (for labels) }.
function factorCombinations(spec) {
  let out = [[]];
  for (const f of spec.factors || []) {
    const path = String(f.path || '').replace(/^(foraging|sanet)\./, '');
    const short = path.split('.').pop();
    const levels = (f.values || []).map((v) => ({ path, short, text: String(v), key: specLevelKey(v) }));
    out = out.flatMap((c) => levels.map((l) => [...c, l]));
  }
  return out;
}
function levelsLabel(c) {
  return (c.levels || []).map((l) => ` ${l.short}=${l.text}`).join('');
}
const levelsKey = (levels) => (levels || []).map((l) => l.key).join('|');
const runLevelsKey = (r) => (r.factorLevels || []).map(runLevelKey).join('|');
// Appends the cell's levels to a request's query (factorLevels=path=value, repeated).
function addLevels(q, c) {
  for (const l of c.levels || []) q.append('factorLevels', `${l.path}=${l.text}`);
  return q;
}
// A label for a message with factor_levels (fits, division-of-labour cells).
function messageLevels(m) {
  return (m.factorLevels || []).map((l) => ` ${String(l.path).split('.').pop()}=${l.value}`).join('');
}
function shortPolicy(p) {
  return { VARIABLE_DELTA: 'VD', FIXED_DELTA: 'FD', ALWAYS_OUT: 'AO', ALLIANCE: 'ALLIANCE', LI: 'Li' }[p] || p;
}

// ---- the page lifecycle ----------------------------------------------------------------------

// What the current page holds: aborted and cleared on navigation.
let page = null;
function newPage() {
  if (page) {
    page.abort.abort();
    page.timers.forEach(clearInterval);
  }
  document.querySelectorAll('canvas').forEach((c) => { const ch = Chart.getChart(c); if (ch) ch.destroy(); });
  page = { abort: new AbortController(), timers: [] };
  return page;
}
const alive = (p) => p === page && !p.abort.signal.aborted;

function route() {
  const hash = location.hash.replace(/^#/, '') || '/';
  const [path, query] = hash.split('?');
  const params = new URLSearchParams(query || '');
  const p = newPage();
  const main = $('#main');
  fill(main);
  document.querySelectorAll('header nav a').forEach((a) => a.classList.remove('active'));
  let m;
  if ((m = path.match(/^\/experiments\/(\d+)$/))) return experimentPage(p, main, m[1]);
  if ((m = path.match(/^\/runs\/(\d+)$/))) return runPage(p, main, m[1], params.get('experiment'));
  if (path === '/submit') { $('#nav-submit').classList.add('active'); return submitPage(p, main); }
  $('#nav-list').classList.add('active');
  return listPage(p, main, params);
}

function showError(where, e) {
  if (e && e.name === 'AbortError') return;
  if (e instanceof ApiError && e.code === 'FAILED_PRECONDITION') {  // e.g. no finished runs yet
    fill(where, h('span', { class: 'muted' }, e.message));
    return;
  }
  fill(where, h('p', { class: 'error' }, e instanceof ApiError ? `${e.code || e.status}: ${e.message}` : String(e)));
}

// ---- experiments list ------------------------------------------------------------------------

// Client-side ETA from the progress rate over the last minute (the list has no eta field).
const progressHistory = new Map();  // id -> [{t, p}]
function listEta(e) {
  if (e.state !== 'RUNNING') return null;
  const now = Date.now() / 1000;
  const hist = progressHistory.get(e.id) || [];
  hist.push({ t: now, p: e.progress });
  while (hist.length > 2 && now - hist[0].t > 60) hist.shift();
  progressHistory.set(e.id, hist);
  const first = hist[0];
  if (hist.length < 2 || e.progress <= first.p || now - first.t < 2) return null;
  return (1 - e.progress) * (now - first.t) / (e.progress - first.p);
}

function listPage(p, main, params) {
  const filter = params.get('state') || '';
  const select = h('select', { id: 'state-filter', onchange: (ev) => {
    location.hash = ev.target.value ? `#/?state=${ev.target.value}` : '#/';
  } }, h('option', { value: '' }, 'all states'), STATES.map((s) => h('option', { value: s, selected: s === filter }, s)));
  const count = h('span', { class: 'muted' });
  const body = h('tbody');
  main.append(
    h('h1', {}, 'Experiments'),
    h('div', { class: 'toolbar' }, h('label', { for: 'state-filter' }, 'State'), select, count,
      h('a', { href: '#/submit' }, 'Submit an experiment')),
    h('table', { id: 'experiments' },
      h('thead', {}, h('tr', {}, h('th', { class: 'num' }, 'id'), h('th', {}, 'name'), h('th', {}, 'state'),
        h('th', {}, 'progress'), h('th', {}, 'created'), h('th', { class: 'num' }, 'runs'))),
      body));
  let last = '';
  const refresh = async () => {
    try {
      const exps = await allPages('/v1/experiments', 'experiments', 1000, p.abort.signal);
      if (!alive(p)) return;
      const shown = exps.filter((e) => !filter || e.state === filter)
        .sort((a, b) => Number(b.id) - Number(a.id));
      const etas = new Map(shown.map((e) => [e.id, listEta(e)]));
      const key = JSON.stringify(shown) + JSON.stringify([...etas.values()].map((x) => x && Math.round(x)));
      if (key === last) return;
      last = key;
      count.textContent = `${shown.length} of ${exps.length}`;
      fill(body, ...shown.map((e) => {
        const eta = etas.get(e.id);
        const done = e.runsSucceeded + e.runsFailed + e.runsCancelled;
        return h('tr', { 'data-id': e.id, 'data-state': e.state, 'data-progress': e.progress },
          h('td', { class: 'num' }, e.id),
          h('td', {}, h('a', { href: `#/experiments/${e.id}` }, e.name || '(unnamed)')),
          h('td', {}, stateBadge(e.state)),
          h('td', {}, progressBar(shownProgress(e), e.state), ' ',
            h('span', { class: 'pct' }, progressText(e)),
            eta != null ? h('span', { class: 'muted eta' }, ` · eta ${fmtDuration(eta)}`) : null,
            queueText(e) ? h('span', { class: 'muted queue', 'data-queue-position': e.queuePosition }, ` · ${queueText(e)}`) : null),
          h('td', {}, fmtDate(e.createdAtMs)),
          h('td', { class: 'num', title: `${e.runsSucceeded} succeeded, ${e.runsFailed} failed, ${e.runsCancelled} cancelled, ${e.runsRunning} running` },
            `${done} / ${e.runsTotal}`));
      }));
      if (!shown.length) body.append(h('tr', {}, h('td', { colspan: 6, class: 'muted' }, 'No experiments.')));
    } catch (e) {
      if (alive(p)) showError(count, e);
    }
  };
  refresh();
  p.timers.push(setInterval(refresh, 1500));
}

// ---- experiment page -------------------------------------------------------------------------

function experimentPage(p, main, id) {
  const header = h('div', { class: 'card', id: 'exp-header' }, 'Loading…');
  const sections = h('div', { id: 'exp-sections' });
  main.append(header, sections);
  const ctx = { p, id, exp: null, eta: 0, runs: [], results: new Map(), entropy: new Map(),
                lastDone: -1, built: false, drawPending: false };

  const onExperiment = (exp, eta) => {
    if (!alive(p)) return;
    ctx.exp = exp;
    ctx.eta = eta;
    renderHeader(ctx, header);
    if (!ctx.built) { ctx.built = true; buildSections(ctx, sections); }
    const done = exp.runsSucceeded + exp.runsFailed + exp.runsCancelled;
    if (done !== ctx.lastDone) {
      ctx.lastDone = done;
      refreshData(ctx);
    }
  };

  api(`/v1/experiments/${id}`, { signal: p.abort.signal }).then((exp) => {
    onExperiment(exp, 0);
    if (TERMINAL.has(exp.state)) return;
    // Live: the Watch stream; if it cannot be opened (429: too many streams), poll.
    stream(`/v1/experiments/${id}:watch`, (ev) => onExperiment(ev.experiment, ev.etaS || 0), p.abort.signal)
      .catch((e) => {
        if (!alive(p)) return;
        p.timers.push(setInterval(() => api(`/v1/experiments/${id}`, { signal: p.abort.signal })
          .then((x) => onExperiment(x, 0)).catch(() => {}), 1500));
      });
  }).catch((e) => showError(header, e));
}

// The header is built once and then updated in place, so that the cancel button keeps its state
// (and focus) across the Watch events.
function renderHeader(ctx, header) {
  const e = ctx.exp;
  if (!ctx.hdr) {
    const cancel = h('button', { id: 'cancel', class: 'danger' }, 'Cancel experiment');
    const msg = h('span', { class: 'error' });
    let armed = null;
    const disarm = () => { armed = null; cancel.classList.remove('armed'); cancel.textContent = 'Cancel experiment'; };
    cancel.addEventListener('click', async () => {
      if (!armed) {  // two clicks: the first arms the button for a few seconds
        cancel.classList.add('armed');
        cancel.textContent = 'Click again to cancel';
        armed = setTimeout(disarm, 4000);
        return;
      }
      clearTimeout(armed);
      disarm();
      cancel.disabled = true;
      try {
        ctx.exp = await api(`/v1/experiments/${ctx.id}:cancel`, { method: 'POST', body: {} });
        renderHeader(ctx, header);
      } catch (err) { cancel.disabled = false; showError(msg, err); }
    });
    // The export (GET /v1/experiments/{id}:export): the files of `dolsim export` as a zip or tar.
    const download = (format) => {
      const a = h('a', { id: `export-${format}`, class: 'button', href: `/v1/experiments/${ctx.id}:export?format=${format}`,
                         download: `experiment-${ctx.id}.${format}` }, `Download (${format})`);
      a.addEventListener('click', async (ev) => {
        if (!Object.keys(authHeaders()).length) return;  // open mode: the plain link
        // A link sends no Authorization header: fetch with it, then save the blob.
        ev.preventDefault();
        try {
          const res = await fetch(a.href, { headers: authHeaders() });
          if (!res.ok) throw new ApiError(res.status, await res.json().catch(() => ({ message: res.statusText })));
          const url = URL.createObjectURL(await res.blob());
          const save = h('a', { href: url, download: a.getAttribute('download') });
          document.body.append(save);
          save.click();
          save.remove();
          setTimeout(() => URL.revokeObjectURL(url), 60000);
        } catch (err) { showError(msg, err); }
      });
      return a;
    };
    ctx.hdr = { title: h('h1'), bar: h('span'), pct: h('span', { id: 'exp-progress' }), runs: h('span', { class: 'muted' }),
                eta: h('span', { id: 'exp-eta' }), kv: h('dl', { class: 'kv' }), cancel, msg };
    const H = ctx.hdr;
    fill(header, H.title, h('div', { class: 'toolbar' }, H.bar, H.pct, H.runs, H.eta, cancel, download('zip'), download('tar'), msg), H.kv);
  }
  const H = ctx.hdr;
  const done = e.runsSucceeded + e.runsFailed + e.runsCancelled;
  fill(H.title, `${e.name || '(unnamed)'} `, h('span', { class: 'muted' }, `#${e.id}`), ' ', stateBadge(e.state));
  fill(H.bar, progressBar(shownProgress(e), e.state));
  H.pct.textContent = progressText(e);
  H.pct.dataset.progress = e.progress;
  const queued = Math.max(0, e.runsTotal - done - e.runsRunning);
  H.runs.textContent = `${e.runsTotal} runs: ${e.runsSucceeded} succeeded, ${e.runsFailed} failed, ${e.runsCancelled} cancelled, ${e.runsRunning} running, ${queued} queued`;
  H.eta.textContent = e.state === 'RUNNING' && ctx.eta > 0 ? `eta ${fmtDuration(ctx.eta)}` : queueText(e);
  if (TERMINAL.has(e.state)) H.cancel.disabled = true;
  const kind = e.spec && e.spec.sanet ? 'SANET' : 'prey retrieval';
  fill(H.kv, ...[
    h('dt', {}, 'kind'), h('dd', {}, kind),
    h('dt', {}, 'created'), h('dd', {}, fmtDate(e.createdAtMs)),
    Number(e.finishedAtMs) ? [h('dt', {}, 'finished'), h('dd', {}, fmtDate(e.finishedAtMs))] : null,
    e.requestId ? [h('dt', {}, 'request id'), h('dd', {}, e.requestId)] : null].flat().filter(Boolean));
}

function buildSections(ctx, root) {
  const e = ctx.exp;
  const sanet = !!(e.spec && e.spec.sanet);
  ctx.sanet = sanet;
  root.append(
    h('details', { class: 'card' }, h('summary', {}, 'Spec'), h('pre', { id: 'spec' }, JSON.stringify(e.spec, null, 2))),
    h('h2', {}, 'Summary'), h('div', { id: 'summary', class: 'card' }, h('span', { class: 'muted' }, 'No finished runs yet.')));
  if (!sanet) {
    root.append(
      h('h2', {}, 'Efficiency and performance by cell (Figs. 4.7, 5.3)'),
      h('p', { class: 'caption', id: 'results-status' }),
      h('div', { class: 'grid2', id: 'box-grid' },
        h('div', { class: 'card' }, canvasBox('chart-efficiency'), h('p', { class: 'caption' }, 'Efficiency ν = prey retrieved / group duty time (Eq. 4.4), one value per run; box: quartiles and median, whiskers: 1.5 IQR.')),
        h('div', { class: 'card' }, canvasBox('chart-performance'), h('p', { class: 'caption' }, 'Performance: prey retrieved per run.'))),
      h('h2', {}, 'Distribution over time (Figs. 4.13, 4.14, 5.10)'),
      h('div', { class: 'card', id: 'heat-card' }),
      h('h2', {}, 'Division of labour (Fig. 4.15)'),
      h('div', { class: 'card' }, canvasBox('chart-dol'), h('p', { class: 'caption', id: 'dol-caption' })),
      h('h2', {}, 'Efficiency model, Eq. 4.5: ν = γ D^α / G^β'),
      h('div', { class: 'card', id: 'fit' }, h('span', { class: 'muted' }, 'Fitted when runs have finished.')));
    buildHeatCard(ctx, $('#heat-card', root));
  } else {
    root.append(
      h('h2', {}, 'Hierarchic social entropy at the sample times (Fig. 6.9)'),
      h('p', { class: 'caption', id: 'results-status' }),
      h('div', { class: 'card' }, canvasBox('chart-entropy', 'tall'), h('p', { class: 'caption' }, 'One box per robots level (and factor level) and sample time over the runs, help densities pooled; lines: the box\'s cell\'s lower bound (uniform task probabilities) and upper-bound estimate (Sec. 6.9), the median over its help densities, dashed across when every cell has the same.')),
      h('h2', {}, 'Task distributions (Figs. 6.10–6.15)'),
      h('div', { class: 'card', id: 'task-card' }));
    buildTaskCard(ctx, $('#task-card', root));
  }
  root.append(h('h2', {}, 'Runs'), h('div', { class: 'card', id: 'runs' }));
}

// Refetch what depends on finished runs (throttled: at most every 2 s while running).
function refreshData(ctx) {
  const now = Date.now();
  if (ctx.refreshing) { ctx.again = true; return; }
  // Every 2 s while running, longer for big experiments (a summary reads every run): 10 s at 2,000.
  const every = Math.max(2000, 5 * (ctx.exp.runsTotal || 0));
  if (!TERMINAL.has(ctx.exp.state) && ctx.lastRefresh && now - ctx.lastRefresh < every) {
    if (!ctx.again) { ctx.again = true; setTimeout(() => { ctx.again = false; refreshData(ctx); }, every - (now - ctx.lastRefresh)); }
    return;
  }
  ctx.lastRefresh = now;
  ctx.refreshing = true;
  const { p, id } = ctx;
  const sig = p.abort.signal;
  const jobs = [
    api(`/v1/experiments/${id}/summary`, { signal: sig }).then((s) => alive(p) && renderSummary(ctx, s)).catch((e) => alive(p) && showError($('#summary'), e)),
    allPages(`/v1/experiments/${id}/runs`, 'runs', 10000, sig).then((runs) => {
      if (!alive(p)) return;
      ctx.runs = runs;
      renderRuns(ctx);
      // The box plots group the results by the runs' cells: draw once both are here.
      return ctx.sanet ? null : scheduleDraw(ctx, drawBoxes);
    }).catch((e) => alive(p) && showError($('#runs'), e)),
  ];
  if (!ctx.sanet) {
    // In parallel with the runs: results need no run list (ListRunResults pages by experiment).
    jobs.push(loadResults(ctx).catch((e) => alive(p) && showError($('#results-status'), e)));
    jobs.push(loadHeat(ctx), loadDivisionOfLabour(ctx));
    if (TERMINAL.has(ctx.exp.state)) jobs.push(loadFit(ctx));
  } else {
    // The entropy samples carry their runs' robots: no need to wait for the runs list.
    jobs.push(loadEntropy(ctx).catch((e) => alive(p) && showError($('#results-status'), e)));
    jobs.push(loadTasks(ctx));
  }
  Promise.allSettled(jobs).then(() => {
    ctx.refreshing = false;
    if (ctx.again && alive(p)) { ctx.again = false; refreshData(ctx); }
  });
}

function renderSummary(ctx, s) {
  const el = $('#summary');
  ctx.summary = s;
  if (!ctx.sanet) {
    const rows = s.groups || [];
    if (!rows.length) return;
    fill(el, h('div', { class: 'scroll' }, h('table', { id: 'summary-table' },
      h('thead', {}, h('tr', {}, ['policy', 'robot', 'G', 'D (1/s)', 'runs', 'median ν', 'median retrieved', 'median retrieved / appeared', 'foragers', 'undecided', 'loafers', 'classes by', 'most active']
        .map((t, i) => h('th', { class: i >= 2 && i !== 11 ? 'num' : '' }, t)))),
      h('tbody', {}, rows.map((g) => h('tr', {},
        h('td', {}, `${g.policy}${messageLevels(g)}`), h('td', {}, g.robot), h('td', { class: 'num' }, g.groupSize), h('td', { class: 'num' }, g.density),
        h('td', { class: 'num' }, g.runs), h('td', { class: 'num' }, fmt(g.medianEfficiency)), h('td', { class: 'num' }, fmt(g.medianPerformance)),
        h('td', { class: 'num' }, g.medianRelativePerformance != null ? fmt(g.medianRelativePerformance) : '–'),
        h('td', { class: 'num' }, pct(g.foragerFraction)), h('td', { class: 'num' }, pct(g.undecidedFraction)), h('td', { class: 'num' }, pct(g.loaferFraction)),
        h('td', {}, g.classifiedBy), h('td', { class: 'num' }, pct(g.mostActiveFraction))))))),
      h('p', { class: 'caption' }, `${s.runs} finished runs, ${fmt(s.simulatedSeconds)} simulated s in ${fmt(s.wallSeconds)} s of run time.`));
  } else {
    const rows = s.sanetGroups || [];
    if (!rows.length) return;
    const times = [...new Set(rows.flatMap((g) => Object.keys(g.medianEntropy || {}).map(Number)))].sort((a, b) => a - b);
    fill(el, h('div', { class: 'scroll' }, h('table', { id: 'summary-table' },
      h('thead', {}, h('tr', {}, ['robots', 'help density (1/s)', 'runs', ...times.map((t) => `S(${t} s)`), 'lower bound', 'upper bound est.', 'delivery ratio', 'help served']
        .map((t) => h('th', { class: 'num' }, t)))),
      h('tbody', {}, rows.map((g) => h('tr', {},
        h('td', { class: 'num' }, `${g.robots}${messageLevels(g)}`), h('td', { class: 'num' }, fmt(g.helpDensity)), h('td', { class: 'num' }, g.runs),
        times.map((t) => h('td', { class: 'num' }, fmt((g.medianEntropy || {})[String(t)]))),
        h('td', { class: 'num' }, fmt(g.lowerBound)), h('td', { class: 'num' }, fmt(g.upperBoundEstimate)),
        h('td', { class: 'num' }, fmt(g.deliveryRatio)), h('td', { class: 'num' }, g.helpServedRatio != null ? fmt(g.helpServedRatio) : '–')))))));
  }
}

const RUNS_PER_PAGE = 100;
function renderRuns(ctx) {
  const el = $('#runs');
  const runs = ctx.runs;
  const pages = Math.max(1, Math.ceil(runs.length / RUNS_PER_PAGE));
  ctx.runPage = Math.min(ctx.runPage || 0, pages - 1);
  const draw = () => {
    const from = ctx.runPage * RUNS_PER_PAGE;
    const shown = runs.slice(from, from + RUNS_PER_PAGE);
    const foraging = !ctx.sanet;
    fill(el, 
      h('div', { class: 'pager' },
        h('button', { disabled: ctx.runPage === 0, onclick: () => { ctx.runPage--; draw(); } }, '‹ previous'),
        h('span', { class: 'muted' }, `runs ${runs.length ? from + 1 : 0}–${from + shown.length} of ${runs.length}`),
        h('button', { disabled: ctx.runPage >= pages - 1, onclick: () => { ctx.runPage++; draw(); } }, 'next ›')),
      h('table', { id: 'runs-table' },
        h('thead', {}, h('tr', {}, ['run', 'index', 'state', ...(foraging ? ['policy', 'G', 'D'] : ['robots', 'help density']), 'instance', 'simulated s', 'wall s', 'error']
          .map((t) => h('th', {}, t)))),
        h('tbody', {}, shown.map((r) => h('tr', { 'data-run': r.id },
          h('td', {}, h('a', { href: `#/runs/${r.id}?experiment=${r.experimentId}` }, r.id)), h('td', { class: 'num' }, r.runIndex), h('td', {}, stateBadge(r.state)),
          foraging ? [h('td', {}, r.policy), h('td', { class: 'num' }, r.groupSize), h('td', { class: 'num' }, r.density)]
                   : [h('td', { class: 'num' }, r.robots), h('td', { class: 'num' }, fmt(r.helpDensity))],
          h('td', { class: 'num' }, r.instance), h('td', { class: 'num' }, fmt(r.simulatedS)), h('td', { class: 'num' }, fmt(r.wallSeconds)),
          h('td', { class: 'error' }, r.error || ''))))));
  };
  draw();
}

// Cells (policy x group size x density) in the spec's order.
function foragingCells(ctx) {
  const f = ctx.exp.spec.foraging || {};
  const combos = factorCombinations(ctx.exp.spec);
  const cells = [];
  for (const policy of f.policies || []) {
    for (const groupSize of [...(f.groupSizes || [])].sort((a, b) => a - b)) {
      for (const density of [...(f.densities || [])].sort((a, b) => a - b)) {
        for (const levels of combos) cells.push({ policy, groupSize, density, levels });
      }
    }
  }
  return cells;
}
// A cell's key; a run's (cellKey(r) with r.factorLevels) is the key of its cell.
const cellKey = (c) => `${c.policy}|${c.groupSize}|${c.density}|${c.levels ? levelsKey(c.levels) : runLevelsKey(c)}`;

// Requests a redraw of the per-run charts, at most once a second while data streams in.
function scheduleDraw(ctx, draw) {
  if (ctx.drawPending) return;
  ctx.drawPending = true;
  setTimeout(() => { ctx.drawPending = false; if (alive(ctx.p)) draw(ctx); }, 1000);
}

// Many categories: the chart gets wider than the page and scrolls sideways (14 px a category).
function widen(canvas, categories) {
  const box = canvas.parentElement;
  box.style.width = categories > 40 ? `${categories * 14 + 80}px` : '';
  box.parentElement.classList.toggle('hscroll', categories > 40);
}

// Run results of SUCCEEDED runs (kept: a finished run's result never changes), 500 runs a call
// (ListRunResults; one GetRunResult a run took 25-34 s for 2,000 runs).
async function loadResults(ctx) {
  const succeeded = ctx.exp.runsSucceeded || 0;
  if (ctx.results.size >= succeeded) { scheduleDraw(ctx, drawBoxes); return; }
  const status = $('#results-status');
  let token = '';
  do {
    let page;
    try {
      page = await api(`/v1/experiments/${ctx.id}/results?pageSize=500${token ? `&pageToken=${encodeURIComponent(token)}` : ''}`,
        { signal: ctx.p.abort.signal });
    } catch (e) { if (e.name === 'AbortError') return; throw e; }
    for (const res of page.results || []) ctx.results.set(res.runId, res);
    token = page.nextPageToken || '';
    if (status) status.textContent = `run results loaded: ${ctx.results.size} of ${succeeded} succeeded runs`;
    scheduleDraw(ctx, drawBoxes);
  } while (token && alive(ctx.p));
  scheduleDraw(ctx, drawBoxes);
}

function drawBoxes(ctx) {
  const cells = foragingCells(ctx);
  const policies = [...new Set(cells.map((c) => c.policy))];
  const groups = new Map(cells.map((c) => [cellKey(c), { eff: [], perf: [] }]));
  for (const r of ctx.runs) {
    const res = ctx.results.get(r.id);
    const g = res && groups.get(cellKey(r));
    if (!g) continue;
    g.eff.push(res.efficiency);
    g.perf.push(res.preyRetrieved);
  }
  const labels = cells.map(cellLabel);
  const colorIndex = cells.map((c) => policies.indexOf(c.policy));
  widen($('#chart-efficiency'), labels.length);
  widen($('#chart-performance'), labels.length);
  $('#box-grid').classList.toggle('wide', labels.length > 40);
  DolCharts.boxPlot($('#chart-efficiency'), { labels, groups: cells.map((c) => groups.get(cellKey(c)).eff), colorIndex, yTitle: 'efficiency ν (prey / s)' });
  DolCharts.boxPlot($('#chart-performance'), { labels, groups: cells.map((c) => groups.get(cellKey(c)).perf), colorIndex, yTitle: 'prey retrieved' });
}

// Heat map of P_l (or T_l / 1/P_l) over time for one cell, with a time slider.
function buildHeatCard(ctx, card) {
  const cells = foragingCells(ctx);
  const cellSel = h('select', { id: 'heat-cell' }, cells.map((c, i) => h('option', { value: i }, cellLabel(c))));
  // Default: the first adaptive cell (always-out has constant P_l).
  const firstAdaptive = cells.findIndex((c) => c.policy !== 'ALWAYS_OUT');
  cellSel.value = String(Math.max(0, firstAdaptive));
  const valueSel = h('select', { id: 'heat-value' }, h('option', { value: 'PL' }, 'P_l'), h('option', { value: 'MEAN_REST_S' }, 'mean rest time (T_l, or 1/P_l)'));
  const setDefaultValue = () => { valueSel.value = TIME_POLICIES.has(cells[Number(cellSel.value)]?.policy) ? 'MEAN_REST_S' : 'PL'; };
  setDefaultValue();
  const slider = h('input', { type: 'range', id: 'heat-time', min: 0, max: 0, value: 0 });
  const sliderLabel = h('span', { id: 'heat-time-label' });
  cellSel.addEventListener('change', () => { setDefaultValue(); ctx.heatTime = null; loadHeat(ctx); });
  valueSel.addEventListener('change', () => loadHeat(ctx));
  slider.addEventListener('input', () => { ctx.heatTime = Number(slider.value); drawHeatSlice(ctx); });
  card.append(
    h('div', { class: 'toolbar' }, h('label', { for: 'heat-cell' }, 'Cell'), cellSel, h('label', { for: 'heat-value' }, 'Value'), valueSel),
    h('div', { class: 'split' },
      h('div', {}, canvasBox('chart-heat', 'tall')),
      h('div', {}, canvasBox('chart-heat-slice', 'tall'))),
    h('div', { class: 'slider' }, h('label', { for: 'heat-time' }, 'Time'), slider, sliderLabel),
    h('p', { class: 'caption', id: 'heat-caption' }));
  ctx.heat = { cells, cellSel, valueSel, slider, sliderLabel };
}

async function loadHeat(ctx) {
  const H = ctx.heat;
  if (!H || !H.cells.length) return;
  const c = H.cells[Number(H.cellSel.value)];
  const value = H.valueSel.value;
  const q = addLevels(new URLSearchParams({ policy: c.policy, groupSize: c.groupSize, density: c.density, value }), c);
  try {
    const d = await api(`/v1/experiments/${ctx.id}/pl-distribution?${q}`, { signal: ctx.p.abort.signal });
    if (!alive(ctx.p)) return;
    H.data = d;
    H.value = value;
    const counts = (d.counts || []).map((r) => r.counts || []);
    const nT = counts.length;
    H.slider.max = String(Math.max(0, nT - 1));
    if (ctx.heatTime == null || ctx.heatTime >= nT) ctx.heatTime = Math.max(0, nT - 1);
    H.slider.value = String(ctx.heatTime);
    const yTitle = value === 'PL' ? 'P_l (1/s)' : 'mean rest time (s)';
    DolCharts.heatMap($('#chart-heat'), { timeEdges: d.timeEdgesS || [], valueEdges: d.valueEdges || [], counts, xTitle: 'time bin start (s)', yTitle, selected: ctx.heatTime });
    $('#heat-caption').textContent = `${cellLabel(c)}: ${d.runs} runs; colour: robot observations at the start of each time bin (white: none, dark purple: few, yellow: ${DolCharts.fmt(Chart.getChart($('#chart-heat')).$max)}). Right: the bin chosen with the slider.`;
    drawHeatSlice(ctx);
  } catch (e) {
    if (alive(ctx.p)) showError($('#heat-caption'), e);
  }
}

function drawHeatSlice(ctx) {
  const H = ctx.heat;
  const d = H.data;
  if (!d) return;
  const t = ctx.heatTime;
  const edges = d.timeEdgesS || [];
  const row = ((d.counts || [])[t] || {}).counts || [];
  const ve = d.valueEdges || [];
  H.sliderLabel.textContent = edges.length > t + 1 ? `${fmt(edges[t])}–${fmt(edges[t + 1])} s` : '';
  const heat = Chart.getChart($('#chart-heat'));
  if (heat) DolCharts.selectBin(heat, t);
  const labels = ve.slice(0, -1).map((lo, i) => `${fmt(lo)}–${fmt(ve[i + 1])}`);
  const canvas = $('#chart-heat-slice');
  let chart = Chart.getChart(canvas);
  const data = { labels, datasets: [{ label: 'robots', data: row, backgroundColor: DolCharts.alpha('#2f6fdb', 0.7), barPercentage: 1, categoryPercentage: 0.95 }] };
  if (chart) { chart.data = data; chart.update('none'); return; }
  new Chart(canvas, { type: 'bar', data, options: { indexAxis: 'y', plugins: { legend: { display: false } },
    scales: { y: { reverse: true, title: { display: true, text: H.value === 'PL' ? 'P_l (1/s)' : 'mean rest time (s)' } },
              x: { title: { display: true, text: 'robot observations' }, beginAtZero: true } } } });
}

async function loadDivisionOfLabour(ctx) {
  try {
    // The server's default grid step (100 s) is refused for runs shorter than that.
    const duration = (ctx.exp.spec.foraging || {}).durationS || 0;
    const step = duration > 0 && duration < 100 ? `?mostActiveStepS=${duration}` : '';
    const d = await api(`/v1/experiments/${ctx.id}/division-of-labour${step}`, { signal: ctx.p.abort.signal });
    if (!alive(ctx.p)) return;
    const cells = (d.cells || []).filter((c) => c.runs > 0);
    const labels = [];
    const series = { forager: [], undecided: [], loafer: [] };
    for (const c of cells) {
      for (const pr of c.proportions || []) {
        labels.push([`${shortPolicy(c.policy)} G=${c.groupSize} D=${c.density}${messageLevels(c)}`, `at ${fmt(pr.tS)} s`]);
        series.forager.push(pr.foragerFraction);
        series.undecided.push(pr.undecidedFraction);
        series.loafer.push(pr.loaferFraction);
      }
    }
    const canvas = $('#chart-dol');
    widen(canvas, labels.length);
    const old = Chart.getChart(canvas);
    if (old) old.destroy();
    new Chart(canvas, {
      type: 'bar',
      data: { labels, datasets: [
        { label: 'foragers', data: series.forager, backgroundColor: '#19a979' },
        { label: 'undecided', data: series.undecided, backgroundColor: '#c9ced8' },
        { label: 'loafers', data: series.loafer, backgroundColor: '#e8743b' }] },
      options: { scales: { x: { stacked: true, ticks: { autoSkip: false, maxRotation: 60 } },
                           y: { stacked: true, min: 0, max: 1, title: { display: true, text: 'fraction of robots' } } },
                 plugins: { tooltip: { callbacks: { label: (i) => `${i.dataset.label}: ${pct(i.parsed.y)}` } } } },
    });
    $('#dol-caption').textContent = `Classes at each density change and at the end, over the robots of each cell's runs: by P_l (forager P_l > ${d.foragerAbove}, loafer P_l < ${d.loaferBelow}) or, for ALLIANCE and Li, by T_l (forager T_l ≤ ${d.foragerTlS} s, loafer T_l > ${d.loaferTlS} s).`;
  } catch (e) {
    if (alive(ctx.p)) showError($('#dol-caption'), e);
  }
}

async function loadFit(ctx) {
  const el = $('#fit');
  try {
    const m = await api(`/v1/experiments/${ctx.id}/efficiency-model`, { signal: ctx.p.abort.signal });
    if (!alive(ctx.p)) return;
    const robot = (ctx.exp.spec.foraging || {}).robot;
    const tableName = robot === 'MINDSBOT' ? 'Table 5.5 (MindS-bots)' : 'Table 4.4 (s-bots)';
    const thesis = THESIS_FITS[tableName];
    const ci = (e) => (e ? `${fmt(e.value)} [${fmt(e.lower)}, ${fmt(e.upper)}]` : '–');
    const tci = (v) => (v ? `${v[0]} [${v[1]}, ${v[2]}]` : '–');
    fill(el, 
      h('table', { id: 'fit-table' },
        h('thead', {},
          h('tr', {}, h('th', { rowspan: 2 }, 'policy'), h('th', { colspan: 3 }, `this experiment (${Math.round(100 * (m.confidence || 0.95))} % intervals)`),
            h('th', { class: 'num', rowspan: 2 }, 'runs used'), h('th', { class: 'num', rowspan: 2 }, 'R²'), h('th', { colspan: 3, class: 'thesis' }, `thesis, ${tableName}`)),
          h('tr', {}, ['α', 'β', 'γ'].map((t) => h('th', {}, t)), ['α', 'β', 'γ'].map((t) => h('th', { class: 'thesis' }, t)))),
        h('tbody', {}, (m.fits || []).map((f) => {
          const t = thesis[f.policy];
          return h('tr', {}, h('td', {}, `${f.policy}${messageLevels(f)}`), h('td', {}, ci(f.alpha)), h('td', {}, ci(f.beta)), h('td', {}, ci(f.gamma)),
            h('td', { class: 'num' }, `${f.nUsed} / ${f.nInput}`), h('td', { class: 'num' }, fmt(f.rSquared)),
            h('td', { class: 'thesis' }, tci(t && t.alpha)), h('td', { class: 'thesis' }, tci(t && t.beta)), h('td', { class: 'thesis' }, tci(t && t.gamma)));
        }))),
      ...(m.crossovers && m.crossovers.length ? m.crossovers : m.crossover ? [m.crossover] : []).map((x) => h('p', {}, x.description)),
      h('p', { class: 'caption' }, `ln ν = α ln D − β ln G + ln γ, by least squares over the runs (${m.outlierRule || 'outliers removed'}).`));
  } catch (e) {
    if (alive(ctx.p)) fill(el, h('p', { class: 'muted', id: 'fit-error' }, `No fit: ${e.message}`));
  }
}

// ---- SANET -----------------------------------------------------------------------------------

function sanetLevels(ctx) {
  const s = ctx.exp.spec.sanet || {};
  const robots = [...(s.robots && s.robots.length ? s.robots : [4, 8, 12])].sort((a, b) => a - b);
  const helps = [...(s.helpDensities && s.helpDensities.length ? s.helpDensities : [12.5e-6, 25e-6, 50e-6])].sort((a, b) => a - b);
  const duration = s.durationS || 3600;
  const method = s.measurement && s.measurement.entropyMethod === 'BALCH_CU' ? 'balchCu' : 'singleLinkage';
  return { robots, helps, duration, method };
}

// The sample times of Fig. 6.9 within the run's duration: 0, 120, 1200, 2400, 3600, then every
// 1200 s, and the duration.
function entropyTimes(duration) {
  const times = [0, 120, 1200, 2400, 3600].filter((t) => t <= duration);
  for (let t = 4800; t <= duration; t += 1200) times.push(t);
  if (!times.includes(Math.floor(duration))) times.push(Math.floor(duration));
  return times;
}

// Every SUCCEEDED run's entropy at the sample times, 1,000 runs a request (ListEntropySamples,
// GET /v1/experiments/ID/entropy-samples): two requests for a 2,000-run experiment, not 2,000.
async function loadEntropy(ctx) {
  const succeeded = ctx.exp.runsSucceeded || 0;
  if (ctx.entropy.size >= succeeded) { scheduleDraw(ctx, drawEntropy); return; }
  const { duration } = sanetLevels(ctx);
  const times = entropyTimes(duration).map((t) => `timesS=${t}`).join('&');
  const status = $('#results-status');
  let token = '';
  do {
    let page;
    try {
      page = await api(`/v1/experiments/${ctx.id}/entropy-samples?${times}&pageSize=1000${token ? `&pageToken=${encodeURIComponent(token)}` : ''}`,
        { signal: ctx.p.abort.signal });
    } catch (e) { if (e.name === 'AbortError') return; throw e; }
    for (const r of page.runs || []) ctx.entropy.set(r.runId, r);
    token = page.nextPageToken || '';
    if (status) status.textContent = `entropy samples loaded: ${ctx.entropy.size} of ${succeeded} succeeded runs`;
    scheduleDraw(ctx, drawEntropy);
  } while (token && alive(ctx.p));
  scheduleDraw(ctx, drawEntropy);
}

function drawEntropy(ctx) {
  const { robots, duration, method } = sanetLevels(ctx);
  const times = entropyTimes(duration);
  const labels = [];
  const groups = [];
  const colorIndex = [];
  const samples = [...ctx.entropy.values()];
  // Sweeps: a box per factor combination too (the runs' levels, by run id).
  const combos = factorCombinations(ctx.exp.spec);
  const runLevels = new Map((ctx.runs || []).map((r) => [r.id, runLevelsKey(r)]));
  robots.forEach((n, ri) => combos.forEach((levels) => times.forEach((t) => {
    labels.push(`${n} robots${levelsLabel({ levels })}, ${t} s`);
    colorIndex.push(ri);
    const vals = [];
    for (const r of samples) {
      if (r.robots !== n) continue;
      if (combos.length > 1 && runLevels.get(r.runId) !== levelsKey(levels)) continue;
      const pt = (r.points || []).find((q) => (q.tS || 0) === t);
      if (pt && pt[method] != null) vals.push(pt[method]);
    }
    groups.push(vals);
  })));
  const s = ctx.summary && ctx.summary.sanetGroups ? ctx.summary.sanetGroups : [];
  const med = (xs) => { const a = xs.filter(Number.isFinite).sort((x, y) => x - y); return a.length ? DolCharts.quantile(a, 0.5) : null; };
  // Each box's bounds are its cell's (robots and levels; the median over the help densities,
  // which the boxes pool): the bounds differ with the robots and with a swept mote grid.
  const cellBound = (n, levels, key) => med(s.filter((g) => g.robots === n
      && (combos.length < 2 || runLevelsKey(g) === levelsKey(levels))).map((g) => g[key]));
  const perBox = (key) => robots.flatMap((n) => combos.flatMap((levels) => {
    const v = cellBound(n, levels, key);
    return times.map(() => v);
  }));
  const extra = [];
  for (const [key, name, color] of [['lowerBound', 'lower bound', '#667085'], ['upperBoundEstimate', 'upper-bound estimate', '#c0392b']]) {
    const data = perBox(key);
    const values = [...new Set(data.filter((v) => v != null))];
    if (values.length === 1) {  // one value for every box: a dashed line across
      extra.push({ type: 'line', label: `${name} ${fmt(values[0])}`, data, borderColor: color, borderDash: [6, 4], pointRadius: 0, borderWidth: 1.5 });
    } else if (values.length > 1) {  // a dash on each box at its cell's value
      extra.push({ type: 'line', label: `${name} (each box's cell)`, data, showLine: false, pointStyle: 'line', pointRadius: 14, pointBorderWidth: 2, borderColor: color, backgroundColor: color });
    }
  }
  DolCharts.boxPlot($('#chart-entropy'), { labels, groups, colorIndex, yTitle: 'hierarchic social entropy S (bits)', extraDatasets: extra });
}

function buildTaskCard(ctx, card) {
  const { robots, helps } = sanetLevels(ctx);
  const combos = factorCombinations(ctx.exp.spec);
  const cells = robots.flatMap((r) => helps.flatMap((hd) => combos.map((levels) => ({ robots: r, helpDensity: hd, levels }))));
  const cellSel = h('select', { id: 'task-cell' }, cells.map((c, i) => h('option', { value: i }, `${c.robots} robots, help ${fmt(c.helpDensity)}/s${levelsLabel(c)}`)));
  const agentSel = h('select', { id: 'task-agents' }, ['ALL', 'MOTES', 'ROBOTS'].map((a) => h('option', { value: a }, a.toLowerCase())));
  const slider = h('input', { type: 'range', id: 'task-time', min: 0, max: 0, value: 0 });
  const label = h('span', { id: 'task-time-label' });
  cellSel.addEventListener('change', () => loadTasks(ctx));
  agentSel.addEventListener('change', () => loadTasks(ctx));
  slider.addEventListener('input', () => { ctx.taskTime = Number(slider.value); drawTaskSelection(ctx); });
  card.append(
    h('div', { class: 'toolbar' }, h('label', { for: 'task-cell' }, 'Cell'), cellSel, h('label', { for: 'task-agents' }, 'Agents'), agentSel),
    h('div', { class: 'grid2' }, [0, 1, 2, 3].map((i) => h('div', {}, h('p', { class: 'caption', id: `task-title-${i}` }), canvasBox(`chart-task-${i}`, 'short')))),
    h('div', { class: 'slider' }, h('label', { for: 'task-time' }, 'Time'), slider, label),
    h('p', { class: 'caption', id: 'task-caption' }));
  ctx.tasks = { cells, cellSel, agentSel, slider, label };
}

async function loadTasks(ctx) {
  const T = ctx.tasks;
  const c = T.cells[Number(T.cellSel.value)];
  // About a dozen time bins, each a whole number of snapshot periods.
  const { duration } = sanetLevels(ctx);
  const m = (ctx.exp.spec.sanet || {}).measurement || {};
  const period = m.snapshotPeriodS || 60;
  const timeBinS = period * Math.max(1, Math.round(duration / 12 / period));
  // Ten stripes of 0.1, those of Figs. 6.10-6.15. P takes discrete values (each τ moves in steps
  // of Δτ between τ_min and τ_max, Eqs. 6.2-6.3), so finer bins leave stripes that no value can
  // reach, which look like missing data.
  const q = addLevels(new URLSearchParams({ robots: c.robots, helpDensity: c.helpDensity, agents: T.agentSel.value, timeBinS, valueBins: 10 }), c);
  try {
    const d = await api(`/v1/experiments/${ctx.id}/task-distribution?${q}`, { signal: ctx.p.abort.signal });
    if (!alive(ctx.p)) return;
    T.data = d;
    const nT = Math.max(0, (d.timeEdgesS || []).length - 1);
    T.slider.max = String(Math.max(0, nT - 1));
    if (ctx.taskTime == null || ctx.taskTime >= nT) ctx.taskTime = Math.max(0, nT - 1);
    T.slider.value = String(ctx.taskTime);
    (d.tasks || []).forEach((task, i) => {
      $(`#task-title-${i}`).textContent = task.task;
      DolCharts.heatMap($(`#chart-task-${i}`), { timeEdges: d.timeEdgesS || [], valueEdges: d.valueEdges || [],
        counts: (task.counts || []).map((r) => r.counts || []), xTitle: 'time bin start (s)', yTitle: 'P(task)', selected: ctx.taskTime });
    });
    $('#task-caption').textContent = `${d.runs} runs with snapshots; colour: agent snapshots per probability bin of 0.1, as in Figs. 6.10-6.15 (white: none, yellow: most). A task probability takes discrete values (τ moves in steps of Δτ), so with few runs some bins stay white. The slider marks a time bin in all four.`;
    drawTaskSelection(ctx);
  } catch (e) {
    if (alive(ctx.p)) showError($('#task-caption'), e);
  }
}

function drawTaskSelection(ctx) {
  const T = ctx.tasks;
  const edges = (T.data && T.data.timeEdgesS) || [];
  const t = ctx.taskTime;
  T.label.textContent = edges.length > t + 1 ? `${fmt(edges[t])}–${fmt(edges[t + 1])} s` : '';
  for (let i = 0; i < 4; i++) {
    const ch = Chart.getChart($(`#chart-task-${i}`));
    if (ch) DolCharts.selectBin(ch, t);
  }
}

// ---- run page --------------------------------------------------------------------------------

async function runPage(p, main, runId, experimentId) {
  const head = h('div', { class: 'card', id: 'run-header' }, 'Loading…');
  main.append(head);
  const sig = p.abort.signal;
  try {
    const result = await api(`/v1/runs/${runId}/result`, { signal: sig }).catch((e) => (e.status === 404 || e.status === 400 || e.status === 409 ? { error: e } : Promise.reject(e)));
    if (!alive(p)) return;
    const sanet = result && result.sanet && result.sanet.motes > 0;
    fill(head, h('h1', {}, `Run ${runId}`));
    // The run's factors come from its experiment's run list (the result does not carry them).
    if (experimentId) {
      allPages(`/v1/experiments/${experimentId}/runs`, 'runs', 10000, sig).then((runs) => {
        const r = runs.find((x) => String(x.id) === String(runId));
        if (!r || !alive(p)) return;
        const factors = r.kind === 'sanet'
          ? [['robots', r.robots], ['help density (1/s)', fmt(r.helpDensity)]]
          : [['policy', r.policy], ['robot', r.robot], ['physics', r.physics], ['group size', r.groupSize], ['density (1/s)', r.density],
             ['speed factors', (r.speedFactors || []).join(', ') || '1']];
        fill(head, 
          h('h1', {}, `Run ${runId} `, stateBadge(r.state)),
          h('dl', { class: 'kv', id: 'run-factors' },
            [['experiment', h('a', { href: `#/experiments/${experimentId}` }, `#${experimentId}`)], ['run index', r.runIndex], ...factors,
             ['instance', r.instance], ['simulated (s)', fmt(r.simulatedS)], ['wall (s)', fmt(r.wallSeconds)], r.error ? ['error', r.error] : null]
              .filter(Boolean).map(([k, v]) => [h('dt', {}, k), h('dd', {}, v)])));
      }).catch(() => {});
    }
    main.append(h('h2', {}, 'Result'), h('div', { class: 'card', id: 'run-result' }));
    renderRunResult($('#run-result'), result);
    if (!sanet) {
      main.append(
        h('h2', {}, 'P_l of every robot'),
        h('div', { class: 'card' },
          h('div', { class: 'toolbar' }, h('label', {}, 'Show'), h('select', { id: 'trace-value' }, h('option', { value: 'pl' }, 'P_l'), h('option', { value: 'tlS' }, 'T_l (ALLIANCE, Li)')),
            h('button', { id: 'zoom-reset' }, 'Reset zoom'), h('span', { class: 'muted' }, 'wheel: zoom, drag: pan, double click: reset')),
          canvasBox('chart-pl', 'tall'), h('p', { class: 'caption', id: 'pl-caption' })),
        h('h2', {}, 'State transitions'),
        h('div', { class: 'card' }, canvasBox('chart-states', 'tall'), h('p', { class: 'caption', id: 'states-caption' })));
      await Promise.all([drawPlTrace(p, runId, result), drawStates(p, runId, result)]);
    } else {
      main.append(h('h2', {}, 'Hierarchic social entropy'), h('div', { class: 'card' }, canvasBox('chart-run-entropy', 'tall')));
      const tr = await api(`/v1/runs/${runId}/entropy`, { signal: sig });
      if (!alive(p)) return;
      const pts = tr.points || [];
      const ch = new Chart($('#chart-run-entropy'), { type: 'line', data: { datasets: [
        { label: 'single linkage', data: pts.map((q) => ({ x: q.tS, y: q.singleLinkage })), borderColor: DolCharts.color(0), pointRadius: 0 },
        { label: "Balch's Cu", data: pts.map((q) => ({ x: q.tS, y: q.balchCu })), borderColor: DolCharts.color(1), pointRadius: 0 }] },
        options: { parsing: false, scales: { x: { type: 'linear', title: { display: true, text: 'time (s)' } }, y: { title: { display: true, text: 'S (bits)' } } } } });
      DolCharts.attachZoom(ch, 0, pts.length ? pts[pts.length - 1].tS : 1);
    }
  } catch (e) {
    if (alive(p)) showError(head, e);
  }
}

function renderRunResult(el, r) {
  if (!r || r.error) {
    fill(el, h('p', { class: 'muted' }, r && r.error ? `No result: ${r.error.message}` : 'No result.'));
    return;
  }
  if (r.sanet && r.sanet.motes > 0) {
    const s = r.sanet;
    fill(el, h('dl', { class: 'kv', id: 'result-kv' },
      [['motes', s.motes], ['robots', s.robots], ['events', s.events], ['entropy method', s.entropyMethod],
      ['lower bound', fmt(s.lowerBound)], ['upper-bound estimate', fmt(s.upperBoundEstimate)], ['final entropy', fmt(s.finalEntropy)],
      ['delivery ratio', fmt(s.deliveryRatio)], ['help raised / served', `${s.helpRaised} / ${s.helpServed}`],
      ['median time to serve (s)', s.medianTimeToServeS != null ? fmt(s.medianTimeToServeS) : '–']]
      .map(([k, v]) => [h('dt', {}, k), h('dd', {}, String(v))])));
    return;
  }
  fill(el, 
    h('dl', { class: 'kv', id: 'result-kv' }, [['prey appeared', r.preyAppeared], ['prey retrieved', r.preyRetrieved],
      ['group duty time (s)', fmt(r.groupDutyTimeS)], ['efficiency ν (1/s)', fmt(r.efficiency)], ['simulated (s)', fmt(r.simulatedS)]]
      .map(([k, v]) => [h('dt', {}, k), h('dd', {}, String(v))])),
    h('table', { id: 'robots-table', style: 'margin-top:.6em' },
      h('thead', {}, h('tr', {}, ['robot', 'speed factor', 'retrieved', 'failures', 'duty time (s)', 'final P_l', 'final mean rest (s)', 'class'].map((t) => h('th', {}, t)))),
      h('tbody', {}, (r.robots || []).map((b) => h('tr', {}, h('td', {}, b.robot), h('td', { class: 'num' }, fmt(b.speedFactor)), h('td', { class: 'num' }, b.retrieved),
        h('td', { class: 'num' }, b.failures), h('td', { class: 'num' }, fmt(b.dutyTimeS)), h('td', { class: 'num' }, fmt(b.finalPl)),
        h('td', { class: 'num' }, fmt(b.finalMeanRestS)), h('td', {}, b.finalClass))))));
}

async function drawPlTrace(p, runId, result) {
  const d = await api(`/v1/runs/${runId}/pl?format=json`, { signal: p.abort.signal });
  if (!alive(p)) return;
  const pts = d.points || [];
  const end = Math.max(result && result.simulatedS ? result.simulatedS : 0, ...pts.map((q) => q.tS));
  const hasTl = pts.some((q) => q.tlS != null);
  const sel = $('#trace-value');
  sel.value = hasTl ? 'tlS' : 'pl';
  const build = () => {
    const key = sel.value;
    const byRobot = new Map();
    for (const q of pts) {
      if (key === 'tlS' && q.tlS == null) continue;
      if (!byRobot.has(q.robot)) byRobot.set(q.robot, []);
      byRobot.get(q.robot).push({ x: q.tS, y: q[key] });
    }
    // Change points: the value holds until the next one, and to the end of the run.
    for (const arr of byRobot.values()) if (arr.length && arr[arr.length - 1].x < end) arr.push({ x: end, y: arr[arr.length - 1].y });
    return [...byRobot.entries()].sort((a, b) => a[0] - b[0]).map(([robot, data]) => ({
      label: `robot ${robot}`, data, stepped: true, borderColor: DolCharts.color(robot), backgroundColor: DolCharts.color(robot),
      pointRadius: 0, borderWidth: 1.5 }));
  };
  const canvas = $('#chart-pl');
  const chart = new Chart(canvas, { type: 'line', data: { datasets: build() },
    options: { parsing: false, interaction: { mode: 'nearest', intersect: false },
      scales: { x: { type: 'linear', min: 0, max: end, title: { display: true, text: 'time (s)' } },
                y: { title: { display: true, text: sel.value === 'pl' ? 'P_l (1/s)' : 'T_l (s)' } } } } });
  DolCharts.attachZoom(chart, 0, end);
  $('#zoom-reset').addEventListener('click', () => chart.$zoom.reset());
  sel.addEventListener('change', () => {
    chart.data.datasets = build();
    chart.options.scales.y.title.text = sel.value === 'pl' ? 'P_l (1/s)' : 'T_l (s)';
    chart.update('none');
  });
  $('#pl-caption').textContent = `${pts.length} change points of ${new Set(pts.map((q) => q.robot)).size} robots over ${fmt(end)} s (GetPlTrace).`;
}

const STATE_COLORS = { REST: '#c9ced8', SEARCH: '#2f6fdb', RETRIEVE: '#19a979', DEPOSIT: '#945ecf', GIVE_UP: '#e8743b' };
async function drawStates(p, runId, result) {
  const csv = await api(`/v1/runs/${runId}:export?kind=TRANSITIONS`, { signal: p.abort.signal, accept: 'text/csv' });
  if (!alive(p)) return;
  const lines = csv.trim().split('\n');
  const header = lines.shift().split(',');
  const col = (n) => header.indexOf(n);
  const [iR, iT, iFrom, iTo] = [col('robot'), col('t_s'), col('from_state'), col('to_state')];
  const end = result && result.simulatedS ? result.simulatedS : 0;
  const rows = lines.map((l) => l.split(',')).map((f) => ({ robot: Number(f[iR]), t: Number(f[iT]), from: f[iFrom], to: f[iTo] }));
  const robots = [...new Set(rows.map((r) => r.robot))].sort((a, b) => a - b);
  const segs = new Map();  // state -> [{x: [a, b], y}]
  const counts = new Map();
  for (const robot of robots) {
    const mine = rows.filter((r) => r.robot === robot).sort((a, b) => a.t - b.t);
    let t0 = 0;
    let state = mine.length ? mine[0].from : 'REST';
    for (const r of mine) {
      if (r.t > t0) (segs.get(state) || segs.set(state, []).get(state)).push({ x: [t0, r.t], y: `robot ${robot}` });
      counts.set(`${r.from}→${r.to}`, (counts.get(`${r.from}→${r.to}`) || 0) + 1);
      t0 = r.t;
      state = r.to;
    }
    const last = Math.max(end, t0);
    if (last > t0) (segs.get(state) || segs.set(state, []).get(state)).push({ x: [t0, last], y: `robot ${robot}` });
  }
  const maxT = Math.max(end, ...rows.map((r) => r.t));
  const chart = new Chart($('#chart-states'), { type: 'bar',
    data: { labels: robots.map((r) => `robot ${r}`), datasets: [...segs.entries()].map(([state, data]) => ({
      label: state, data, backgroundColor: STATE_COLORS[state] || '#999', grouped: false, barPercentage: 0.8, categoryPercentage: 1 })) },
    options: { indexAxis: 'y', scales: { x: { type: 'linear', min: 0, max: maxT, title: { display: true, text: 'time (s)' } } },
      plugins: { tooltip: { callbacks: { label: (i) => `${i.dataset.label} ${fmt(i.raw.x[0])}–${fmt(i.raw.x[1])} s` } } } } });
  DolCharts.attachZoom(chart, 0, maxT);
  const top = [...counts.entries()].sort((a, b) => b[1] - a[1]).map(([k, v]) => `${k} ${v}`).join(', ');
  $('#states-caption').textContent = `${rows.length} transitions (ExportTrace TRANSITIONS): ${top}.`;
}

// ---- submit ----------------------------------------------------------------------------------

const EXAMPLE_SPEC = {
  name: 'demo', seed: 1, instances: 4,
  foraging: { robot: 'SBOT', physics: 'PLANAR', groupSizes: [2, 4], densities: [0.01, 0.03],
              policies: ['VARIABLE_DELTA', 'ALWAYS_OUT'], durationS: 1200 },
};

// The leaves of a parsed spec with their paths as validation messages name them
// ("foraging.densities[1]").
function leaves(value, path = '', out = []) {
  if (Array.isArray(value)) {
    if (!value.length) out.push({ path, value: '[]' });
    value.forEach((v, i) => leaves(v, `${path}[${i}]`, out));
  } else if (value && typeof value === 'object') {
    const keys = Object.keys(value);
    if (!keys.length) out.push({ path, value: '{}' });
    for (const k of keys) leaves(value[k], path ? `${path}.${k}` : k, out);
  } else {
    out.push({ path, value: JSON.stringify(value) });
  }
  return out;
}

// "foraging.densities[1]: -0.01 is out of range; allowed [0, 1]; name: ..." -> [{path, message}].
function parseErrors(message) {
  return message.split(/;\s+(?=[A-Za-z_][\w.[\]]*:\s)/).map((part) => {
    const m = part.match(/^\s*(?:spec\.)?([A-Za-z_][\w]*(?:\[\d+\]|\.[A-Za-z_]\w*)*):\s+(.*)$/s);
    return m ? { path: m[1], message: m[2] } : { path: '', message: part };
  });
}

function submitPage(p, main) {
  const text = h('textarea', { id: 'spec-text', spellcheck: 'false' }, JSON.stringify(EXAMPLE_SPEC, null, 2));
  const file = h('input', { type: 'file', id: 'spec-file', accept: '.json,application/json' });
  const reqId = h('input', { type: 'text', id: 'request-id', placeholder: 'optional: idempotent resubmission' });
  const submit = h('button', { class: 'primary', id: 'submit' }, 'Submit');
  const status = h('div', { id: 'submit-status' });
  const outline = h('div', { id: 'outline' });
  file.addEventListener('change', async () => { if (file.files[0]) { text.value = await file.files[0].text(); renderOutline(); } });
  const renderOutline = (errors = []) => {
    let spec;
    try { spec = JSON.parse(text.value); } catch (e) {
      fill(outline, h('p', { class: 'field-error', 'data-field': '' }, `Not JSON: ${e.message}`));
      return;
    }
    const rows = leaves(spec);
    const byPath = new Map(rows.map((r) => [r.path, r]));
    // An error names a leaf, or a field the spec lacks (it then gets its own row).
    const unplaced = [];
    for (const e of errors) {
      if (!e.path) { unplaced.push(e); continue; }
      let row = byPath.get(e.path);
      if (!row) { row = { path: e.path, value: '(not set)' }; rows.push(row); byPath.set(e.path, row); }
      (row.errors = row.errors || []).push(e.message);
    }
    fill(outline, 
      unplaced.map((e) => h('p', { class: 'field-error', 'data-field': '' }, e.message)),
      h('table', { class: 'outline' }, h('thead', {}, h('tr', {}, h('th', {}, 'field'), h('th', {}, 'value'), h('th', {}, ''))),
        h('tbody', {}, rows.map((r) => h('tr', { 'data-path': r.path, class: r.errors ? 'has-error' : '' },
          h('td', { class: 'path' }, r.path), h('td', {}, r.value),
          h('td', { class: 'err' }, r.errors ? h('span', { class: 'field-error', 'data-field': r.path }, r.errors.join('; ')) : ''))))));
    const first = outline.querySelector('.field-error');
    if (first && errors.length) first.scrollIntoView({ block: 'nearest' });
  };
  text.addEventListener('input', () => renderOutline());
  submit.addEventListener('click', async () => {
    submit.disabled = true;
    fill(status, h('span', { class: 'muted' }, 'Submitting…'));
    try {
      // The text as typed: the server's strict JSON checks apply, and its line numbers are ours.
      const body = `{"spec": ${text.value}${reqId.value ? `, "requestId": ${JSON.stringify(reqId.value)}` : ''}}`;
      const exp = await api('/v1/experiments', { method: 'POST', rawBody: body });
      location.hash = `#/experiments/${exp.id}`;
    } catch (e) {
      submit.disabled = false;
      if (!(e instanceof ApiError)) { showError(status, e); return; }
      const errors = parseErrors(e.message);
      fill(status, h('p', { class: 'error', id: 'submit-error' }, `${e.code || e.status}: ${errors.length} problem${errors.length > 1 ? 's' : ''}; see beside the fields below.`));
      renderOutline(errors);
    }
  });
  main.append(
    h('h1', {}, 'Submit an experiment'),
    h('p', { class: 'muted' }, 'An ExperimentSpec in protobuf\'s JSON mapping (proto/dolsim/v1/spec.proto; examples/ has the thesis\'s). Paste it or load a file.'),
    h('div', { class: 'toolbar' }, file, h('label', { for: 'request-id' }, 'Request id'), reqId, submit),
    status,
    h('div', { class: 'split even' }, h('div', {}, text), h('div', {}, h('h2', { style: 'margin-top:0' }, 'Fields'), outline)));
  renderOutline();
}

// ---- start -----------------------------------------------------------------------------------

function startHealth() {
  const el = $('#health');
  const check = () => fetch('/healthz').then((r) => r.json()).then((j) => { el.textContent = `server ${j.status.toLowerCase()}`; })
    .catch(() => { el.textContent = 'server unreachable'; });
  check();
  setInterval(check, 10000);
}

function startToken() {
  const input = $('#token');
  input.value = sessionStorage.getItem('dolsim.token') || '';
  input.addEventListener('change', () => {
    if (input.value) sessionStorage.setItem('dolsim.token', input.value);
    else sessionStorage.removeItem('dolsim.token');
    route();
  });
}

window.addEventListener('hashchange', route);
startToken();
startHealth();
route();
