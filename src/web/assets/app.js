// The stereodist page: live view (MJPEG), results from server-sent events, status polling,
// and the calibration assistant. Plain JavaScript, no libraries, nothing from elsewhere.
'use strict';

const params = new URLSearchParams(location.search);
const token = params.get('token');
const SVGNS = 'http://www.w3.org/2000/svg';
const COLOURS = ['#4aa3ff', '#3cc46a', '#e0a030', '#e05050', '#b070ff', '#40d0d0'];

function url(path, query) {
  const q = new URLSearchParams(query || {});
  if (token) q.set('token', token);
  const s = q.toString();
  return s ? path + '?' + s : path;
}

function $(id) { return document.getElementById(id); }

function fixed(v, n) { return (typeof v === 'number' && isFinite(v)) ? v.toFixed(n) : '-'; }

function svg(tag, attrs) {
  const e = document.createElementNS(SVGNS, tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  return e;
}

let mode = null;
let side = 'left';

function setMode(m) {
  if (m === mode) return;
  mode = m;
  document.body.classList.remove('mode-run', 'mode-calibration');
  document.body.classList.add('mode-' + m);
  $('mode').textContent = m === 'calibration' ? 'calibration assistant' : 'measuring';
  if (m === 'calibration' && side === 'left') side = 'both';
  updateSideButtons();
  startView();
}

// ---- live view -------------------------------------------------------------------------

function startView() {
  const query = { side: side };
  if (side === 'both') query.width = 1280;
  $('view').src = url('stream.mjpg', query);
}

function updateSideButtons() {
  for (const b of document.querySelectorAll('#sides button')) {
    b.classList.toggle('on', b.dataset.side === side);
  }
}

for (const b of document.querySelectorAll('#sides button')) {
  b.addEventListener('click', () => {
    side = b.dataset.side;
    updateSideButtons();
    startView();
  });
}

// ---- measuring: faces, chart -------------------------------------------------------------

const history = new Map();  // face id -> [{t, z, s}], t in s of the run's time
let lastT = 0;
let chartDirty = false;

function onResult(r) {
  $('frame').textContent = 'frame ' + r.frame + ', t = ' + fixed(r.t_ns / 1e9, 2) + ' s';
  $('frame').dataset.frame = r.frame;
  const body = $('faces').tBodies[0];
  body.textContent = '';
  for (const f of r.faces) {
    const tr = document.createElement('tr');
    tr.dataset.id = f.id;
    const cells = ['#' + f.id, fixed(f.depth_m, 3) + ' m', fixed(f.sigma_m * 1000, 1) + ' mm',
                   fixed(f.xyz_m[0], 3), fixed(f.xyz_m[1], 3), fixed(f.xyz_m[2], 3),
                   fixed(f.confidence, 2)];
    cells.forEach((text, i) => {
      const td = document.createElement('td');
      td.textContent = text;
      if (i === 1) {
        td.className = 'depth';
        td.dataset.depth = f.depth_m;
        td.dataset.frame = r.frame;
      }
      tr.appendChild(td);
    });
    body.appendChild(tr);
  }
  $('noface').hidden = r.faces.length > 0;

  const t = r.t_ns / 1e9;
  if (t < lastT) history.clear();  // a replay started over
  lastT = t;
  for (const f of r.faces) {
    if (!history.has(f.id)) history.set(f.id, []);
    history.get(f.id).push({ t: t, z: f.depth_m, s: f.sigma_m });
  }
  for (const [id, pts] of history) {
    while (pts.length && pts[0].t < t - 60) pts.shift();
    if (!pts.length) history.delete(id);
  }
  chartDirty = true;
}

function drawChart() {
  if (!chartDirty) return;
  chartDirty = false;
  const chart = $('chart');
  const W = 600, H = 240, L = 44, B = 18;
  chart.textContent = '';
  let zmin = Infinity, zmax = -Infinity, first = Infinity;
  for (const pts of history.values()) {
    if (pts.length) first = Math.min(first, pts[0].t);
    for (const p of pts) {
      zmin = Math.min(zmin, p.z - 2 * p.s);
      zmax = Math.max(zmax, p.z + 2 * p.s);
    }
  }
  if (!isFinite(zmin)) return;
  const pad = Math.max(0.02, (zmax - zmin) * 0.08);
  zmin -= pad; zmax += pad;
  // The last minute, or less while the run is younger (10 s at least), so a new run's line
  // is not squeezed into the right edge.
  const t1 = lastT, span = Math.min(60, Math.max(10, t1 - first)), t0 = t1 - span;
  const X = t => L + (t - t0) / span * (W - L - 4);
  const Y = z => 4 + (zmax - z) / (zmax - zmin) * (H - B - 8);
  for (let k = 0; k <= 4; ++k) {
    const z = zmin + (zmax - zmin) * k / 4;
    chart.appendChild(svg('line', { x1: L, x2: W, y1: Y(z), y2: Y(z), class: 'grid' }));
    const label = svg('text', { x: 2, y: Y(z) + 4 });
    label.textContent = z.toFixed(2) + ' m';
    chart.appendChild(label);
  }
  for (let k = 0; k <= 4; ++k) {
    const s = span * k / 4;
    const label = svg('text', { x: X(t0 + s) - 8, y: H - 4 });
    label.textContent = (s - span).toFixed(0) + ' s';
    chart.appendChild(label);
  }
  const legend = [];
  let n = 0;
  for (const [id, pts] of history) {
    const colour = COLOURS[n++ % COLOURS.length];
    const upper = pts.map(p => X(p.t).toFixed(1) + ',' + Y(p.z + 2 * p.s).toFixed(1));
    const lower = pts.map(p => X(p.t).toFixed(1) + ',' + Y(p.z - 2 * p.s).toFixed(1)).reverse();
    chart.appendChild(svg('polygon', { points: upper.concat(lower).join(' '), fill: colour,
                                       class: 'band', 'data-id': id }));
    chart.appendChild(svg('polyline', {
      points: pts.map(p => X(p.t).toFixed(1) + ',' + Y(p.z).toFixed(1)).join(' '),
      stroke: colour, class: 'line', 'data-id': id, 'data-count': pts.length }));
    legend.push('#' + id + ' ' + pts[pts.length - 1].z.toFixed(3) + ' m');
  }
  $('legend').textContent = legend.join('   ');
}
setInterval(drawChart, 250);

function row(table, name, value) {
  const tr = document.createElement('tr');
  const a = document.createElement('td');
  a.textContent = name;
  const b = document.createElement('td');
  b.textContent = value;
  tr.append(a, b);
  table.appendChild(tr);
}

function onRunStatus(s) {
  $('source').textContent = s.source || '';
  const t = $('rig').tBodies[0];
  t.textContent = '';
  for (const c of s.cameras || []) {
    row(t, c.side + ' camera', fixed(c.fps, 1) + ' fps, ' + c.drops + ' dropped, ' +
        c.decode_failures + ' decode failures');
  }
  row(t, 'pairs processed', s.pairs_processed + ' (' + fixed(s.pairs_per_s, 1) + ' /s)');
  row(t, 'pair skew', fixed(s.skew_ms, 2) + ' ms (mean |skew| ' + fixed(s.skew_ms_mean_abs, 2) + ' ms)');
  row(t, 'pipeline per pair', fixed(s.pipeline.ms_per_pair, 2) + ' ms, CPU ' +
      fixed(s.pipeline.cpu_ms_per_pair, 2) + ' ms');
  row(t, 'latency', s.latency_ms === null ? 'n/a (replay)' : fixed(s.latency_ms, 1) + ' ms');
  row(t, 'live-view clients', s.server.stream_clients + ', frames dropped for the view ' +
      s.server.view_frames_dropped);
  const rc = s.rectification;
  const p = $('rectcheck');
  if (rc && rc.verdict) {
    p.textContent = 'Rectification check (' + rc.method + ', ' + rc.points + ' points from ' +
        rc.pairs + ' pairs): mean |dy| ' + fixed(rc.mean_px, 2) + ' px, p95 ' +
        fixed(rc.p95_px, 2) + ' px: ' + rc.verdict;
    p.className = 'run-only verdict-' + rc.verdict;
  } else {
    p.textContent = 'Rectification check: waiting for matched features (shown while watching)';
    p.className = 'run-only dim';
  }
}

// ---- calibration assistant ------------------------------------------------------------------

const PARAMS = [['x', 'X'], ['y', 'Y'], ['size', 'Size'], ['skew', 'Skew']];

function onCalib(s) {
  $('views').textContent = s.views;
  $('pairs').textContent = s.pairs;
  $('minviews').textContent = s.min_views;
  $('recording').textContent = s.recording;
  $('lastdecision').textContent = s.last.decision ? 'pair ' + s.last.pair_id + ': ' + s.last.decision : 'none yet';
  $('refusal').textContent = s.last_refusal || 'none';
  const bars = $('bars');
  if (!bars.children.length) {
    for (const [key, name] of PARAMS) {
      const d = document.createElement('div');
      d.className = 'cbar';
      d.innerHTML = '<span></span><div class="track"><div class="fill"></div></div><span class="dim"></span>';
      d.children[0].textContent = name;
      d.dataset.key = key;
      bars.appendChild(d);
    }
  }
  for (const d of bars.children) {
    const k = d.dataset.key;
    const v = s.coverage[k];
    const fill = d.querySelector('.fill');
    fill.style.width = (100 * v).toFixed(0) + '%';
    fill.classList.toggle('full', v >= 1);
    fill.dataset.progress = v;
    d.children[2].textContent = (100 * v).toFixed(0) + '% (L ' + (100 * s.progress.left[k]).toFixed(0) +
        ' R ' + (100 * s.progress.right[k]).toFixed(0) + ')';
  }
  $('sufficient').textContent = s.sufficient ? 'COVERAGE SUFFICIENT: calibrate now'
      : 'coverage not yet sufficient: move the board to the edges, nearer and farther, and tilt it';
  $('sufficient').className = s.sufficient ? 'verdict-good' : 'dim';
  const rej = $('rejected').tBodies[0];
  rej.textContent = '';
  for (const k in s.rejected) row(rej, 'refused: ' + k, s.rejected[k]);
  const map = $('covmap');
  if (s.image && s.image.width) map.setAttribute('viewBox', '0 0 ' + s.image.width + ' ' + s.image.height);
  map.textContent = '';
  s.outlines.forEach((quads, i) => {
    for (const q of quads) {
      const pts = [];
      for (let k = 0; k < 8; k += 2) pts.push(q[k].toFixed(1) + ',' + q[k + 1].toFixed(1));
      map.appendChild(svg('polygon', { points: pts.join(' '), class: i === 0 ? 'l' : 'r' }));
    }
  });
}

async function post(path, body) {
  const headers = { 'Content-Type': 'application/json', 'X-Stereodist-Request': '1' };
  if (token) headers['X-Stereodist-Token'] = token;
  const res = await fetch(path, { method: 'POST', headers: headers, body: JSON.stringify(body || {}) });
  let j = {};
  try { j = await res.json(); } catch (e) { j = { error: 'bad reply' }; }
  return { status: res.status, body: j };
}

$('calibrate').addEventListener('click', async () => {
  $('calibrate').disabled = true;
  $('actionmsg').textContent = 'calibrating ...';
  const r = await post('api/calibrate');
  $('calibrate').disabled = false;
  if (r.status !== 200) {
    $('actionmsg').textContent = 'Calibrate failed: ' + r.body.error;
    return;
  }
  const j = r.body;
  $('report').hidden = false;
  $('rms').textContent = fixed(j.stereo_rms_px, 4);
  $('rms').dataset.rms = j.stereo_rms_px;
  $('dy').textContent = fixed(j.epipolar_dy_px.mean, 3);
  $('baseline').textContent = fixed(j.baseline_mm, 2);
  $('verdict').textContent = j.verdict + (j.verdict_reason ? ' (' + j.verdict_reason + ')' : '');
  $('verdict').className = 'verdict-' + j.verdict;
  $('reporttext').textContent = j.text;
  if (j.picture) $('reportpic').src = j.picture;
  $('save').disabled = false;
  $('actionmsg').textContent = 'calibrated from ' + j.views_used + ' views; Save writes ' + j.save_path;
});

$('save').addEventListener('click', async () => {
  let r = await post('api/save', {});
  if (r.status === 409 && r.body.exists) {
    if (!confirm(r.body.path + ' exists. Replace it?')) {
      $('actionmsg').textContent = 'not saved: ' + r.body.path + ' kept as it was';
      $('actionmsg').dataset.saved = 'declined';
      return;
    }
    r = await post('api/save', { overwrite: true });
  }
  if (r.status === 200) {
    $('actionmsg').textContent = (r.body.replaced ? 'replaced ' : 'wrote ') + r.body.saved;
    $('actionmsg').dataset.saved = r.body.replaced ? 'replaced' : 'wrote';
  } else {
    $('actionmsg').textContent = 'Save failed: ' + r.body.error;
    $('actionmsg').dataset.saved = 'failed';
  }
});

// ---- connections ------------------------------------------------------------------------------

function connectEvents() {
  const es = new EventSource(url('api/events'));
  es.onopen = () => { $('conn').textContent = 'live'; $('conn').className = 'badge on'; };
  es.onerror = () => { $('conn').textContent = 'no events'; $('conn').className = 'badge off'; };
  es.onmessage = (e) => {
    let j;
    try { j = JSON.parse(e.data); } catch (err) { return; }
    if (j.event === 'calibration') {
      setMode('calibration');
      onCalib(j);
    } else if ('frame' in j) {
      setMode('run');
      onResult(j);
    }
  };
}

async function pollStatus() {
  try {
    const res = await fetch(url('api/status'));
    if (res.ok) {
      const s = await res.json();
      setMode(s.server.mode);
      if (s.server.mode === 'run') onRunStatus(s); else onCalib(s);
    }
  } catch (e) { /* the daemon may have ended */ }
  setTimeout(pollStatus, 1000);
}

pollStatus();
connectEvents();
