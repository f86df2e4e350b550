// The viewer page's script (viewer.html): bundled with three.js by esbuild at build time
// (viz/CMakeLists.txt), so that a viewer file needs no network.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { addLights, figure } from './skeleton3d.js';

const S = JSON.parse(document.getElementById('scene').textContent);
const T = S.frames, J = S.joints.length;
const panels = Math.max(1, S.followers.length);
document.getElementById('title').textContent = S.title;
document.title = 'mixmatch: ' + (S.title || 'motion');

const view = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
renderer.setScissorTest(true);
view.appendChild(renderer.domElement);

const scene = new THREE.Scene();
addLights(scene);

// Bounds of every frame of every figure: the floor, the centre and the camera's distance.
const all = [S.leader, ...S.followers.map(f => f.frames)];
let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
for (const a of all) for (let i = 0; i < a.length; ++i) {
  const c = i % 3; lo[c] = Math.min(lo[c], a[i]); hi[c] = Math.max(hi[c], a[i]);
}
const centre = new THREE.Vector3((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2);
const grid = new THREE.GridHelper(10, 20, 0x999990, 0xcfcfc8);
grid.position.set(centre.x, lo[1], centre.z);
scene.add(grid);

function mean(a) {
  const m = [0, 0, 0];
  for (let i = 0; i < a.length; ++i) m[i % 3] += a[i];
  return m.map(v => v / (a.length / 3));
}

const leaderFig = figure(S.leader_color, S.joints, S.bones);
const leader = { group: leaderFig.group, pose: (t) => leaderFig.pose(S.leader, t * 3 * J) };
scene.add(leader.group);
const followers = S.followers.map(f => {
  const g = figure(f.color, S.joints, S.bones);
  scene.add(g.group);
  return { group: g.group, pose: (t) => g.pose(f.frames, t * 3 * J) };
});

// One orbit camera for every viewport, looking across the line between the two people.
const camera = new THREE.PerspectiveCamera(40, 1, 0.05, 100);
const lm = mean(S.leader), fm = S.followers.length ? mean(S.followers[0].frames) : lm;
let across = new THREE.Vector3(-(fm[2] - lm[2]), 0, fm[0] - lm[0]);
if (across.length() < 0.1) across.set(0, 0, 1);
across.normalize();
if (across.dot(new THREE.Vector3(-centre.x, 0, -centre.z)) < 0) across.negate();
const extent = Math.max(hi[0] - lo[0], hi[2] - lo[2], hi[1] - lo[1]);
camera.position.copy(centre).addScaledVector(across, 2.2 + 1.6 * extent).add(new THREE.Vector3(0, 0.6, 0));
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.copy(centre);
controls.update();

const captions = S.followers.length ? S.followers.map(f => [f.name, f.color]) : [['leader', S.leader_color]];
const captionEls = captions.map(([name, color]) => {
  const d = document.createElement('div'); d.className = 'caption'; d.textContent = name; d.style.color = color;
  view.appendChild(d); return d;
});
document.getElementById('legend').innerHTML =
  `<span class="swatch" style="background:${S.leader_color}"></span>leader` +
  S.followers.map(f => `<span class="swatch" style="background:${f.color}"></span>${f.name.replace(/</g, '&lt;')}`).join('');
// Each follower as an animated skeleton (BVH) to take into Blender, Unity or Unreal.
S.followers.forEach((f, k) => {
  if (!f.bvh) return;
  const a = document.createElement('a');
  a.className = 'download';
  a.textContent = ` [${f.name}.bvh]`;
  a.download = f.name.replace(/[^A-Za-z0-9_.-]+/g, '_') + '.bvh';
  a.href = URL.createObjectURL(new Blob([f.bvh], { type: 'text/plain' }));
  a.dataset.follower = String(k);
  document.getElementById('legend').appendChild(a);
});

// Playback.
const scrub = document.getElementById('scrub'), counter = document.getElementById('counter');
const playBtn = document.getElementById('play'), speedSel = document.getElementById('speed');
scrub.max = String(T - 1);
let frame = 0, clock = 0, playing = true, last = performance.now(), drawn = 0;
function setFrame(t) {
  frame = Math.max(0, Math.min(T - 1, Math.round(t)));
  clock = frame;
  scrub.value = String(frame);
  counter.textContent = `frame ${frame + 1}/${T}`;
}
function setPlaying(p) { playing = p; playBtn.textContent = p ? 'pause' : 'play'; last = performance.now(); }
playBtn.onclick = () => setPlaying(!playing);
scrub.oninput = () => { setPlaying(false); setFrame(Number(scrub.value)); };
window.addEventListener('keydown', e => { if (e.code === 'Space') { e.preventDefault(); setPlaying(!playing); } });

function draw() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h, false);
  renderer.domElement.style.width = w + 'px';
  renderer.domElement.style.height = h + 'px';
  const pw = Math.floor(w / panels);
  leader.pose(frame);
  followers.forEach(f => f.pose(frame));
  camera.aspect = pw / h;
  camera.updateProjectionMatrix();
  for (let k = 0; k < panels; ++k) {
    followers.forEach((f, i) => { f.group.visible = i === k; });
    renderer.setViewport(k * pw, 0, pw, h);
    renderer.setScissor(k * pw, 0, pw, h);
    renderer.render(scene, camera);
    captionEls[k].style.left = (k * pw + 8) + 'px';
  }
  ++drawn;
}
function tick(now) {
  if (playing) {
    clock += (now - last) / 1000 * S.fps * Number(speedSel.value);
    if (clock >= T) clock = 0;
    const f = Math.floor(clock);
    if (f !== frame) { frame = f; scrub.value = String(f); counter.textContent = `frame ${f + 1}/${T}`; }
  }
  last = now;
  controls.update();
  draw();
  requestAnimationFrame(tick);
}
setFrame(0);
requestAnimationFrame(tick);

// For scripts and tests: the state of the page and its controls.
window.mixmatchViewer = {
  get frame() { return frame; }, get playing() { return playing; }, get drawn() { return drawn; },
  frames: T, panels, setFrame(t) { setPlaying(false); setFrame(t); draw(); },
  play() { setPlaying(true); }, pause() { setPlaying(false); },
};
