// granrheo dashboard's page script: polls the dashboard's JSON endpoints about once a second and
// draws the sweeps, the workers, the chosen sweep's G', G'', A/(gamma0 d0)^2 against gamma0 (SVG,
// log axes, one curve per mu, standard-error bars), its jobs, and the chosen job's per-cycle
// series and trajectories. What the browser test reads carries data- attributes: each plotted
// point (data-mu, data-gamma0, data-value, data-se, data-samples), each job row (data-job-id,
// data-state, ...), and <body> (data-polls, data-first-cycles-done, data-cycles-done).
'use strict';

const POLL_MS = 1000;
const SVG_NS = 'http://www.w3.org/2000/svg';
const COLOURS = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#8c564b', '#e377c2',
                 '#17becf', '#7f7f7f', '#bcbd22'];
const page = {
  sweep: new URLSearchParams(location.search).get('sweep'),  // id of the chosen sweep
  job: null,  // the chosen job's row of the job table
  jobId: new URLSearchParams(location.search).get('job'),  // a job to choose once it is listed
  firstCyclesDone: null,
  polls: 0,
  // ?polls=N stops polling after N polls (a still page for a screenshot or a print).
  maxPolls: Number(new URLSearchParams(location.search).get('polls')) || Infinity,
};

function element(tag, attributes, ...children) {
  const svg = ['svg', 'g', 'circle', 'line', 'polyline', 'path', 'text', 'title', 'rect']
                  .includes(tag);
  const node = svg ? document.createElementNS(SVG_NS, tag) : document.createElement(tag);
  for (const [name, value] of Object.entries(attributes || {})) {
    if (value !== null && value !== undefined) node.setAttribute(name, value);
  }
  for (const child of children) node.append(child);
  return node;
}

async function getJson(url) {
  const response = await fetch(url, {cache: 'no-store'});
  const body = await response.json();
  if (!response.ok) throw new Error(body.error || response.statusText);
  return body;
}

function text(value) { return value === null || value === undefined ? '' : String(value); }

function readable(value) {
  if (value === null || value === undefined || value === '') return '';
  if (typeof value !== 'number') return String(value);
  if (Number.isInteger(value)) return String(value);
  return Number(value.toPrecision(4)).toString();
}

function duration(seconds) {
  if (seconds === null || seconds === undefined || seconds < 0) return '';
  if (seconds < 90) return Math.round(seconds) + ' s';
  if (seconds < 5400) return Math.round(seconds / 60) + ' min';
  return (seconds / 3600).toFixed(1) + ' h';
}

// A table from rows: `columns` are [heading, cell(row) -> text or Node, key (data-col)].
function fillTable(table, columns, rows, rowAttributes, onClick) {
  table.replaceChildren(element('tr', {}, ...columns.map(([heading]) => element('th', {}, heading))));
  for (const row of rows) {
    const attributes = rowAttributes ? rowAttributes(row) : {};
    if (onClick) attributes.class = (attributes.class || '') + ' pick';
    const tr = element('tr', attributes);
    for (const [, cell, key, left] of columns) {
      const value = cell(row);
      tr.append(element('td', {'data-col': key, class: left ? 'text' : null},
                        value instanceof Node ? value : text(value)));
    }
    if (onClick) tr.addEventListener('click', () => onClick(row));
    table.append(tr);
  }
}

function progressBar(done, total) {
  const percent = total > 0 ? Math.min(100, 100 * done / total) : 0;
  const bar = element('span', {class: 'bar', title: done + ' / ' + total + ' cycles'},
                      element('span', {style: 'width:' + percent.toFixed(1) + '%'}));
  return element('span', {'data-percent': percent.toFixed(1)}, bar, ' ' + percent.toFixed(0) + '%');
}

function drawSweeps(sweeps) {
  if (!page.sweep && sweeps.length > 0) {
    page.sweep = (sweeps.find((sweep) => sweep.state === 'running') || sweeps[0]).sweep_id;
  }
  fillTable(document.getElementById('sweep-table'), [
    ['name', (s) => s.name, 'name', true],
    ['sweep', (s) => text(s.sweep_id).slice(0, 12), 'sweep_id', true],
    ['state', (s) => s.state, 'state', true],
    ['progress', (s) => progressBar(s.cycles_done, s.cycles_total), 'progress'],
    ['jobs', (s) => s.jobs, 'jobs'],
    ['queued', (s) => s.queued, 'queued'],
    ['leased', (s) => s.leased, 'leased'],
    ['done', (s) => s.done, 'done'],
    ['failed', (s) => s.failed, 'failed'],
    ['cancelled', (s) => s.cancelled, 'cancelled'],
    ['ETA', (s) => duration(s.eta_seconds), 'eta'],
  ], sweeps, (s) => ({
    'data-sweep-id': s.sweep_id, 'data-state': s.state,
    class: s.sweep_id === page.sweep ? 'chosen' : '',
  }), (s) => {
    page.sweep = s.sweep_id;
    page.job = page.jobId = null;
    page.firstCyclesDone = null;
    poll();
  });
}

function drawWorkers(workers) {
  const now = Date.now();
  fillTable(document.getElementById('worker-table'), [
    ['worker', (w) => w.worker, 'worker', true],
    ['jobs leased', (w) => w.jobs_leased, 'jobs_leased'],
    ['sweeps', (w) => w.sweeps, 'sweeps', true],
    ['last contact (UTC)', (w) => w.last_contact, 'last_contact', true],
    ['ago', (w) => duration((now - w.last_contact_unix_ms) / 1000), 'ago'],
  ], workers, (w) => ({'data-worker': w.worker}));
}

// Ticks of a log axis over [low, high] (log10 values): decades, with 2 and 5 when it spans
// less than two decades.
function logTicks(low, high) {
  const ticks = [];
  const steps = high - low < 2 ? [1, 2, 5] : [1];
  for (let decade = Math.floor(low); decade <= Math.ceil(high); ++decade) {
    for (const step of steps) {
      const tick = decade + Math.log10(step);
      if (tick >= low - 1e-9 && tick <= high + 1e-9) ticks.push(tick);
    }
  }
  // Inside one factor of 2 or so: evenly spaced values instead.
  if (ticks.length < 2) {
    return linearTicks(Math.pow(10, low), Math.pow(10, high)).filter((v) => v > 0).map(Math.log10);
  }
  return ticks;
}

function linearTicks(low, high) {
  const span = high - low || 1;
  const step = Math.pow(10, Math.floor(Math.log10(span / 4)));
  const unit = [1, 2, 5, 10].map((m) => m * step).find((s) => span / s <= 6) || step * 10;
  const ticks = [];
  for (let tick = Math.ceil(low / unit) * unit; tick <= high + 1e-12; tick += unit) {
    ticks.push(Number(tick.toPrecision(12)));
  }
  return ticks;
}

function tickLabel(value, log) {
  const x = log ? Math.pow(10, value) : value;
  return Math.abs(x) >= 1e4 || (Math.abs(x) < 1e-3 && x !== 0) ? x.toExponential(0)
                                                                : String(Number(x.toPrecision(3)));
}

// An SVG plot of `series` ([{label, colour, connect, points: [{x, y, low, high, attributes}]}]),
// with error bars where a point has low/high: markers (joined when `connect`), or lines alone
// when `lines`. Returns the <svg>.
function plot({title, xLabel, yLabel, series, logX, logY, lines, name}) {
  const width = 350, height = 240, left = 64, right = 12, top = 24, bottom = 44;
  const svg = element('svg', {width, height, viewBox: `0 0 ${width} ${height}`, 'data-plot': name});
  svg.append(element('text', {x: left, y: 16, 'font-size': 13, 'font-weight': 'bold'}, title));
  const fx = (v) => (logX ? Math.log10(v) : v), fy = (v) => (logY ? Math.log10(v) : v);
  const usable = (v, log) => Number.isFinite(v) && (!log || v > 0);
  const xs = [], ys = [];
  for (const s of series) {
    for (const p of s.points) {
      if (!usable(p.x, logX) || !usable(p.y, logY)) continue;
      xs.push(fx(p.x));
      ys.push(fy(p.y));
      if (usable(p.low, logY)) ys.push(fy(p.low));
      if (usable(p.high, logY)) ys.push(fy(p.high));
    }
  }
  if (xs.length === 0) {
    svg.append(element('text', {x: left, y: height / 2, fill: '#888'}, 'no finished points yet'));
    return svg;
  }
  let [x0, x1] = [Math.min(...xs), Math.max(...xs)], [y0, y1] = [Math.min(...ys), Math.max(...ys)];
  const pad = (a, b, log) => {
    const span = b - a || (log ? 0.5 : Math.abs(a) || 1);
    return [a - 0.06 * span, b + 0.06 * span];
  };
  [x0, x1] = pad(x0, x1, logX);
  [y0, y1] = pad(y0, y1, logY);
  const px = (v) => left + (fx(v) - x0) / (x1 - x0) * (width - left - right);
  const py = (v) => height - bottom - (fy(v) - y0) / (y1 - y0) * (height - top - bottom);
  const axes = element('g', {stroke: '#444', 'font-size': 10});
  axes.append(element('line', {x1: left, y1: height - bottom, x2: width - right, y2: height - bottom}));
  axes.append(element('line', {x1: left, y1: top, x2: left, y2: height - bottom}));
  for (const tick of logX ? logTicks(x0, x1) : linearTicks(x0, x1)) {
    const x = left + (tick - x0) / (x1 - x0) * (width - left - right);
    axes.append(element('line', {x1: x, y1: height - bottom, x2: x, y2: height - bottom + 4}));
    axes.append(element('text', {x, y: height - bottom + 15, 'text-anchor': 'middle', stroke: 'none'},
                        tickLabel(tick, logX)));
  }
  for (const tick of logY ? logTicks(y0, y1) : linearTicks(y0, y1)) {
    const y = height - bottom - (tick - y0) / (y1 - y0) * (height - top - bottom);
    axes.append(element('line', {x1: left - 4, y1: y, x2: left, y2: y}));
    axes.append(element('text', {x: left - 6, y: y + 3, 'text-anchor': 'end', stroke: 'none'},
                        tickLabel(tick, logY)));
  }
  axes.append(element('text', {x: (left + width - right) / 2, y: height - 8, 'text-anchor': 'middle',
                               stroke: 'none', 'font-size': 12}, xLabel));
  axes.append(element('text', {x: 14, y: (top + height - bottom) / 2, 'text-anchor': 'middle',
                               stroke: 'none', 'font-size': 12,
                               transform: `rotate(-90 14 ${(top + height - bottom) / 2})`}, yLabel));
  svg.append(axes);
  series.forEach((s, index) => {
    const group = element('g', {fill: s.colour, stroke: s.colour, 'data-series': s.label});
    const shown = s.points.filter((p) => usable(p.x, logX) && usable(p.y, logY));
    if ((lines || s.connect) && shown.length > 1) {
      group.append(element('polyline', {fill: 'none', 'stroke-width': 1.2,
                                        points: shown.map((p) => `${px(p.x)},${py(p.y)}`).join(' ')}));
    }
    for (const p of shown) {
      if (usable(p.low, logY) || usable(p.high, logY)) {
        const low = usable(p.low, logY) ? py(p.low) : height - bottom;
        const high = usable(p.high, logY) ? py(p.high) : top;
        group.append(element('line', {class: 'error-bar', x1: px(p.x), x2: px(p.x), y1: low, y2: high}));
      }
      if (!lines) {
        group.append(element('circle', Object.assign({class: 'point', cx: px(p.x), cy: py(p.y), r: 3.5},
                                                     p.attributes || {}),
                             element('title', {}, `${s.label}: ${readable(p.x)}, ${readable(p.y)}`)));
      }
    }
    group.append(element('text', {x: width - right - 4, y: top + 12 + 13 * index, 'text-anchor': 'end',
                                  stroke: 'none', 'font-size': 11}, s.label));
    svg.append(group);
  });
  return svg;
}

// One curve per (mu, omega, phi) of the results rows: `key` and `key`_se against gamma0.
function resultSeries(rows, key) {
  const omegas = new Set(rows.map((r) => r.omega)), phis = new Set(rows.map((r) => r.phi));
  const curves = new Map();
  for (const row of rows) {
    if (!(row.samples > 0) || row[key] === null) continue;
    let label = 'mu = ' + readable(row.mu);
    if (omegas.size > 1) label += ', omega = ' + readable(row.omega);
    if (phis.size > 1) label += ', phi = ' + readable(row.phi);
    if (!curves.has(label)) curves.set(label, []);
    const se = row[key + '_se'];
    curves.get(label).push({
      x: row.gamma0, y: row[key],
      low: se === null ? null : row[key] - se, high: se === null ? null : row[key] + se,
      attributes: {'data-mu': row.mu, 'data-gamma0': row.gamma0, 'data-omega': row.omega,
                   'data-phi': row.phi, 'data-value': row[key], 'data-se': text(se),
                   'data-samples': row.samples},
    });
  }
  return [...curves.entries()].map(([label, points], index) => ({
    label, colour: COLOURS[index % COLOURS.length], connect: true,
    points: points.sort((a, b) => a.x - b.x),
  }));
}

function jobQuery(job) {
  return new URLSearchParams({sweep: page.sweep, mu: job.mu, gamma0: job.gamma0, sample: job.sample,
                              omega: job.omega, phi: job.phi}).toString();
}

function drawSweep(body) {
  const status = body.status;
  document.getElementById('sweep').hidden = false;
  document.getElementById('sweep-title').textContent =
      `Sweep ${status.name || ''} ${status.sweep_id}: ${status.state}, ${status.done}/${status.jobs} jobs done` +
      (body.complete ? '' : ' (results hold the samples done so far)');
  const sweepQuery = 'sweep=' + encodeURIComponent(status.sweep_id);
  document.getElementById('sweep-downloads').replaceChildren(
      element('a', {href: '/api/results?format=csv&' + sweepQuery}, 'results.csv'),
      element('a', {href: '/api/jobs?format=csv&' + sweepQuery}, 'jobs.csv'));
  if (page.firstCyclesDone === null) page.firstCyclesDone = status.cycles_done;
  document.body.dataset.sweep = status.sweep_id;
  document.body.dataset.firstCyclesDone = page.firstCyclesDone;
  document.body.dataset.cyclesDone = status.cycles_done;
  document.body.dataset.jobsDone = status.done;
  const gamma = 'gamma0';
  document.getElementById('plots').replaceChildren(
      plot({name: 'storage_modulus', title: "G' (kn)", xLabel: gamma, yLabel: "G'",
            series: resultSeries(body.results, 'storage_modulus'), logX: true, logY: true}),
      plot({name: 'loss_modulus', title: "G'' (kn)", xLabel: gamma, yLabel: "G''",
            series: resultSeries(body.results, 'loss_modulus'), logX: true, logY: true}),
      plot({name: 'loop_area', title: 'A / (gamma0 d0)^2', xLabel: gamma, yLabel: 'A/(gamma0 d0)^2',
            series: resultSeries(body.results, 'loop_area'), logX: true, logY: true}));
  const varies = (key) => new Set(body.jobs.map((j) => j[key])).size > 1;
  const columns = [['job', (j) => text(j.job_id).slice(0, 10), 'job_id', true]];
  if (varies('omega')) columns.push(['omega', (j) => readable(j.omega), 'omega']);
  if (varies('phi')) columns.push(['phi', (j) => readable(j.phi), 'phi']);
  columns.push(
      ['mu', (j) => readable(j.mu), 'mu'], ['gamma0', (j) => readable(j.gamma0), 'gamma0'],
      ['sample', (j) => j.sample, 'sample'],
      ['state', (j) => element('span', {class: 'state-' + j.state}, j.state), 'state', true],
      ['attempts', (j) => j.attempts, 'attempts'], ['worker', (j) => j.worker, 'worker', true],
      ['cycles', (j) => `${j.cycles_done} / ${j.cycles_total}`, 'cycles'],
      ['last report (UTC)', (j) => j.last_update, 'last_update', true],
      ['error', (j) => j.error, 'error', true]);
  const chosen = page.job ? page.job.job_id : page.jobId;
  page.job = chosen ? body.jobs.find((j) => j.job_id === chosen) || null : null;
  fillTable(document.getElementById('job-table'), columns, body.jobs, (j) => ({
    'data-job-id': j.job_id, 'data-state': j.state, 'data-mu': j.mu, 'data-gamma0': j.gamma0,
    'data-sample': j.sample, 'data-omega': j.omega, 'data-phi': j.phi,
    'data-cycles-done': j.cycles_done, 'data-worker': j.worker,
    class: page.job && page.job.job_id === j.job_id ? 'chosen' : '',
  }), (j) => { page.job = j; page.jobId = null; poll(); });
}

async function drawJob() {
  const section = document.getElementById('job');
  if (!page.job) {
    section.hidden = true;
    return;
  }
  const job = page.job, query = jobQuery(job);
  const [cycles, trajectories] = await Promise.all([getJson('/api/cycles?' + query),
                                                    getJson('/api/trajectories?' + query)]);
  section.hidden = false;
  document.getElementById('job-title').textContent =
      `Job ${job.job_id}: mu = ${readable(job.mu)}, gamma0 = ${readable(job.gamma0)}, ` +
      `sample ${job.sample}, ${job.state}, ${cycles.length} cycles`;
  document.getElementById('job-downloads').replaceChildren(
      element('a', {href: '/api/cycles?format=csv&' + query}, 'cycles.csv'),
      element('a', {href: '/api/trajectories?format=csv&' + query}, 'trajectories.csv'));
  const cycleSeries = (key, label, colour) => ({label, colour, points: cycles.map((c) => ({x: c.cycle, y: c[key]}))});
  const particles = new Map();
  for (const sample of trajectories) {
    if (!particles.has(sample.particle)) particles.set(sample.particle, []);
    // From the particle's first sample, so that particles far apart share one scale.
    const path = particles.get(sample.particle);
    const start = path.length > 0 ? path.origin : {x: sample.x, y: sample.y};
    path.origin = start;
    path.push({x: sample.x - start.x, y: sample.y - start.y});
  }
  const paths = [...particles.entries()].map(([particle, points], index) => ({
    label: 'particle ' + particle, colour: COLOURS[index % COLOURS.length], points}));
  const plots = [
    plot({name: 'cycle_moduli', title: "G', G'' per cycle", xLabel: 'cycle', yLabel: 'kn', lines: true,
          series: [cycleSeries('storage_modulus', "G'", COLOURS[0]), cycleSeries('loss_modulus', "G''", COLOURS[1])]}),
    plot({name: 'cycle_loop_area', title: 'A/(gamma0 d0)^2 per cycle', xLabel: 'cycle', yLabel: 'A', lines: true,
          series: [cycleSeries('loop_area', 'A', COLOURS[2])]}),
  ];
  plots.push(paths.length > 0
      ? plot({name: 'trajectories', title: 'non-affine trajectories (last two cycles)',
              xLabel: 'x~ - x~(start) (d0)', yLabel: 'y~ - y~(start) (d0)', lines: true, series: paths})
      : element('p', {}, 'No trajectories: the job traced no particle (submit --trajectory-particles) or has not finished.'));
  document.getElementById('job-plots').replaceChildren(...plots);
}

async function refresh() {
  const overview = await getJson('/api/sweeps');
  drawSweeps(overview.sweeps);
  drawWorkers(overview.workers);
  if (page.sweep) drawSweep(await getJson('/api/sweep?sweep=' + encodeURIComponent(page.sweep)));
  await drawJob();
}

let timer = null;
async function poll() {
  clearTimeout(timer);
  try {
    await refresh();
    document.getElementById('error').textContent = '';
    page.polls += 1;
    document.body.dataset.polls = page.polls;
    document.getElementById('status-line').textContent =
        'updated ' + new Date().toISOString().slice(11, 19) + ' UTC';
  } catch (error) {
    document.getElementById('error').textContent = 'granrheo dashboard: ' + error.message;
    document.body.dataset.error = error.message;
  } finally {
    if (page.polls < page.maxPolls) timer = setTimeout(poll, POLL_MS);
  }
}

poll();
