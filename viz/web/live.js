// The live page's script (live.html, server/live_page.h): bundled with three.js by esbuild at
// build time. Talks to the server's bridge: /api/* for models and leaders, /ws for one
// StreamReaction session in protobuf's JSON mapping.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { addLights, figure } from './skeleton3d.js';

const token = new URLSearchParams(location.search).get('token') || '';
const withToken = (path) => token ? path + (path.includes('?') ? '&' : '?') + 'token=' + encodeURIComponent(token) : path;
const $ = (id) => document.getElementById(id);

// The page's state, also for scripts and tests (window.mixmatchLive).
const live = {
  models: [], model: null, leader: null, leaderName: '', running: false, sent: 0, received: 0,
  started: null, status: null, error: '', follower: null, labels: [], history: [],
  setLabel(values) { values.forEach((v, k) => { const s = sliders[k]; if (s) { s.value = String(v); s.oninput(); } }); },
  start() { start(); }, stop() { stop(); },
};
window.mixmatchLive = live;

function showError(message) { live.error = message; $('error').textContent = message; }
function setStatus(text) { $('status').textContent = text; }

async function api(path, options) {
  const r = await fetch(withToken(path), options);
  const text = await r.text();
  if (!r.ok) throw new Error(text || `${r.status} ${r.statusText}`);
  return JSON.parse(text);
}

// --- 3D view ---------------------------------------------------------------------------------
const view = $('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
addLights(scene);
const grid = new THREE.GridHelper(10, 20, 0x999990, 0xcfcfc8);
scene.add(grid);
const camera = new THREE.PerspectiveCamera(40, 1, 0.05, 100);
const controls = new OrbitControls(camera, renderer.domElement);
// The two figures, rebuilt for each model's skeleton.
function livefigure(color) {
  const group = new THREE.Group();
  let fig = null, J = 0;
  return {
    group,
    setSkeleton(names, parents) {
      group.clear();
      const bones = [];
      parents.forEach((p, c) => { if (p >= 0) bones.push([c, p]); });
      fig = figure(color, names, bones);
      group.add(fig.group);
      J = names.length;
    },
    pose(p) { if (fig && p && p.length === 3 * J) fig.pose(p); },
  };
}
const leaderFig = livefigure(0x3b82f6), followerFig = livefigure(0xf97316);
scene.add(leaderFig.group, followerFig.group);

function frameCamera(frames) {
  let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (const f of frames) for (let i = 0; i < f.length; ++i) { const c = i % 3; lo[c] = Math.min(lo[c], f[i]); hi[c] = Math.max(hi[c], f[i]); }
  const centre = new THREE.Vector3((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2);
  grid.position.set(centre.x, lo[1], centre.z);
  // The follower usually stands within a metre or two of the leader: look from the origin's side.
  const away = new THREE.Vector3(-centre.x, 0, -centre.z);
  if (away.length() < 0.1) away.set(0, 0, 1);
  away.normalize();
  camera.position.copy(centre).addScaledVector(away, 4.5).add(new THREE.Vector3(0, 0.8, 0));
  controls.target.copy(centre);
  controls.update();
}

function draw() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h, false);
  renderer.domElement.style.width = w + 'px';
  renderer.domElement.style.height = h + 'px';
  camera.aspect = w / Math.max(1, h);
  camera.updateProjectionMatrix();
  controls.update();
  renderer.render(scene, camera);
  requestAnimationFrame(draw);
}
requestAnimationFrame(draw);

// --- models, leaders, sliders ------------------------------------------------------------------
let sliders = [], labelDirty = false;
function buildSliders(classes, initial) {
  const box = $('sliders');
  box.innerHTML = '<b>label</b> (drag while it plays)';
  sliders = classes.map((name, k) => {
    const row = document.createElement('label');
    const input = document.createElement('input');
    Object.assign(input, { type: 'range', min: '-1', max: '2', step: '0.05', value: String(initial[k] || 0) });
    input.dataset.k = String(k);
    input.setAttribute('aria-label', name);
    const out = document.createElement('span');
    input.oninput = () => { out.textContent = Number(input.value).toFixed(2); live.labels[k] = Number(input.value); labelDirty = true; };
    row.append(name, input, out);
    box.appendChild(row);
    live.labels[k] = Number(input.value);
    out.textContent = Number(input.value).toFixed(2);
    return input;
  });
}

function useLeader(motion, name) {
  const model = live.model;
  if (!motion.leader || !motion.leader.length) throw new Error(`${name}: no leader frames`);
  if (motion.leader[0].length !== 3 * model.joint_names.length) {
    throw new Error(`${name}: ${motion.leader[0].length / 3} joints, the model has ${model.joint_names.length}`);
  }
  // Where the follower stands at the first frame (the recorded follower's root, or 1 m in front
  // of an uploaded leader): models that face the follower need it, the others ignore it.
  const fs = motion.follower_start;
  live.leader = { fps: motion.fps || model.native_fps, frames: motion.leader,
    followerStart: fs ? { x: fs[0], y: fs[1], z: fs[2] } : undefined };
  live.leaderName = name;
  leaderFig.pose(motion.leader[0]);
  followerFig.group.visible = false;
  frameCamera(motion.leader);
  $('start').disabled = false;
  setStatus(`${name}: ${motion.leader.length} frames at ${live.leader.fps} fps`);
}

async function loadLeader(id) {
  try {
    showError('');
    useLeader(await api('/api/leader?id=' + encodeURIComponent(id)), id);
    const cls = live.leaders.find(l => l.id === id)?.class;
    const k = live.model.class_names.indexOf(cls);
    if (k >= 0 && !live.running) live.setLabel(live.model.class_names.map((_, i) => (i === k ? 1 : 0)));
  } catch (e) { showError(String(e.message || e)); }
}

$('leader').onchange = () => loadLeader($('leader').value);
$('upload').onchange = async () => {
  const file = $('upload').files[0];
  if (!file) return;
  try {
    showError('');
    const text = await file.text();
    const m = live.model;
    const motion = await api(`/api/upload?name=${encodeURIComponent(file.name)}&model=${encodeURIComponent(m.name)}&version=${encodeURIComponent(m.version)}`,
      { method: 'POST', body: text });
    useLeader(motion, file.name);
  } catch (e) { showError(String(e.message || e)); }
};
$('model').onchange = () => {
  live.model = live.models[Number($('model').value)];
  leaderFig.setSkeleton(live.model.joint_names, live.model.parents);
  followerFig.setSkeleton(live.model.joint_names, live.model.parents);
  buildSliders(live.model.class_names, live.model.class_names.map((_, k) => (k === 0 ? 1 : 0)));
};

// --- the stream ------------------------------------------------------------------------------
let timer = null;
function start() {
  if (live.running || !live.leader) return;
  showError('');
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  const ws = new WebSocket(withToken(`${proto}//${location.host}/ws`));
  live.ws = ws; live.running = true; live.sent = 0; live.received = 0; live.status = null; live.started = null;
  live.history = [];
  $('start').textContent = 'stop';
  const frames = live.leader.frames, fps = live.leader.fps;
  ws.onopen = () => {
    ws.send(JSON.stringify({ config: { model: { name: live.model.name, version: live.model.version },
      label: { values: live.labels.slice() }, fps, clientId: 'live-page',
      followerStart: live.leader.followerStart } }));
    labelDirty = false;
    timer = setInterval(() => {
      if (ws.readyState !== WebSocket.OPEN) return;
      const seq = live.sent, pose = frames[seq % frames.length];
      const frame = { seq: String(seq), timestamp: seq / fps, pose: { positions: pose } };
      if (labelDirty) { frame.label = { values: live.labels.slice() }; labelDirty = false; }
      ws.send(JSON.stringify({ frame }));
      leaderFig.pose(pose);
      live.sent++;
      setStatus(`${live.leaderName}: sent ${live.sent}, received ${live.received}`);
    }, 1000 / fps);
  };
  ws.onmessage = (e) => {
    let m;
    try { m = JSON.parse(e.data); } catch { showError('bridge: not JSON: ' + e.data); return; }
    if (m.started) live.started = m.started;
    if (m.frame) {
      live.follower = m.frame.pose.positions;
      live.history.push({ seq: Number(m.frame.seq || 0), positions: live.follower });
      live.received++;
      followerFig.group.visible = true;
      followerFig.pose(live.follower);
    }
    if (m.status) {
      live.status = m.status;
      if (m.status.code !== 'OK') showError(`stream ended: ${m.status.code}: ${m.status.message}`);
    }
  };
  ws.onclose = () => { finish(); };
  ws.onerror = () => { if (!live.status) showError('the connection to the server failed'); };
}
function finish() {
  if (timer) clearInterval(timer);
  timer = null; live.running = false; $('start').textContent = 'start';
}
// Stop sending and half-close: the server answers the frames in flight, then ends the stream
// (its status comes last and the bridge closes the socket).
function stop() {
  if (timer) clearInterval(timer);
  timer = null;
  if (live.ws && live.ws.readyState === WebSocket.OPEN) live.ws.send(JSON.stringify({ writesDone: true }));
  else finish();
}
$('start').onclick = () => (live.running ? stop() : start());

// --- start-up ------------------------------------------------------------------------------
(async () => {
  try {
    live.models = (await api('/api/models')).filter(m => m.streamable);
    if (!live.models.length) throw new Error('the server has no streamable model');
    $('model').innerHTML = live.models.map((m, i) => `<option value="${i}"${m.default ? ' selected' : ''}>${m.name}/${m.version}</option>`).join('');
    $('model').onchange();
    try {
      live.leaders = await api('/api/leaders');
      $('leader').innerHTML = live.leaders.map(l => `<option value="${l.id}">${l.id} (${l.class})</option>`).join('');
      if (live.leaders.length) await loadLeader(live.leaders[0].id);
    } catch (e) {
      live.leaders = [];
      $('leader').innerHTML = '<option>none: upload a file</option>';
      setStatus(String(e.message || e));
    }
    live.ready = true;
  } catch (e) { showError(String(e.message || e)); setStatus('not ready'); }
})();
