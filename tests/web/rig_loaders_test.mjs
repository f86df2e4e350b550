// three.js's BVHLoader and GLTFLoader (the browser side of most web viewers) read the files
// mixmatch writes: a two-person motion whose follower spins through every heading is written by
// `mixmatch convert --out x.bvh` and `--out x.glb`, parsed by the loaders in Node, played with
// an AnimationMixer, and every joint's world position in every frame is compared with the file
// it came from (at most 1 cm). Exit 0 pass, 1 fail, 77 skipped (no three in viz/web).
//
//   node tests/web/rig_loaders_test.mjs MIXMATCH_BIN
import { execFileSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const three = join(here, '..', '..', 'viz', 'web', 'node_modules', 'three');
if (!existsSync(join(three, 'package.json'))) { console.log('SKIP: no three (npm ci --prefix viz/web)'); process.exit(77); }
const THREE = await import(pathToFileURL(join(three, 'build', 'three.module.js')).href);
const { BVHLoader } = await import(pathToFileURL(join(three, 'examples', 'jsm', 'loaders', 'BVHLoader.js')).href);
const { GLTFLoader } = await import(pathToFileURL(join(three, 'examples', 'jsm', 'loaders', 'GLTFLoader.js')).href);

const names = ['HEAD', 'NECK', 'TORSO', 'L_SHOULDER', 'L_ELBOW', 'L_HAND', 'R_SHOULDER', 'R_ELBOW',
  'R_HAND', 'L_HIP', 'L_KNEE', 'L_FOOT', 'R_HIP', 'R_KNEE', 'R_FOOT'];
const parents = [1, 2, -1, 1, 3, 4, 1, 6, 7, 2, 9, 10, 2, 12, 13];
const body = [[0, 1.65, 0], [0, 1.45, 0], [0, 1.2, 0], [0.18, 1.45, 0], [0.3, 1.2, 0.1], [0.35, 0.95, 0.2],
  [-0.18, 1.45, 0], [-0.3, 1.2, 0], [-0.3, 0.95, 0], [0.1, 0.95, 0], [0.1, 0.5, 0.05], [0.1, 0.08, 0],
  [-0.1, 0.95, 0], [-0.1, 0.5, 0], [-0.1, 0.08, 0]];
const T = 48;
const spin = (t) => 2 * Math.PI * t / (T - 1);
const follower = Array.from({ length: T }, (_, t) => body.flatMap(([x, y, z]) => {
  const a = spin(t), c = Math.cos(a), s = Math.sin(a);
  return [1 + c * x + s * z, y, 2 - s * x + c * z];
}));
const leader = Array.from({ length: T }, () => body.flatMap(([x, y, z]) => [x - 1, y, z + 2]));
const dir = mkdtempSync(join(tmpdir(), 'mixmatch-rigs-'));
let failures = 0;
try {
  writeFileSync(join(dir, 'm.json'), JSON.stringify({ fps: 24, units: 'metres', joints: names, parents, leader, follower }));
  execFileSync(process.argv[2], ['convert', '--in', join(dir, 'm.json'), '--out', join(dir, 'f.bvh')], { stdio: 'inherit' });
  execFileSync(process.argv[2], ['convert', '--in', join(dir, 'm.json'), '--out', join(dir, 'f.glb')], { stdio: 'inherit' });
  // Plays `clip` on the hierarchy under `root` and measures every joint against the file.
  const measure = (what, root, clip, find, bones) => {
    const mixer = new THREE.AnimationMixer(root);
    mixer.clipAction(clip).play();
    let worst = 0, where = '';
    const v = new THREE.Vector3();
    for (let t = 0; t < T; ++t) {
      mixer.setTime(t / 24);
      root.updateMatrixWorld(true);
      names.forEach((n, j) => {
        find(n).getWorldPosition(v);
        const e = Math.hypot(v.x - follower[t][3 * j], v.y - follower[t][3 * j + 1], v.z - follower[t][3 * j + 2]);
        if (e > worst) { worst = e; where = `frame ${t} ${n}`; }
      });
    }
    const ok = worst < 0.01 && clip.duration > 0;
    console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}: ${bones} bones, ${T} frames, largest joint error ${(1000 * worst).toFixed(3)} mm (${where})`);
    if (!ok) ++failures;
  };
  const bvh = new BVHLoader().parse(readFileSync(join(dir, 'f.bvh'), 'utf8'));
  const bone = Object.fromEntries(bvh.skeleton.bones.map((b) => [b.name, b]));
  measure('BVHLoader', bvh.skeleton.bones[0], bvh.clip, (n) => bone[n], bvh.skeleton.bones.length);
  const buf = readFileSync(join(dir, 'f.glb'));
  const gltf = await new Promise((resolve, reject) =>
    new GLTFLoader().parse(buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength), '', resolve, reject));
  let skinned = 0, skinBones = 0;
  gltf.scene.traverse((o) => { if (o.isSkinnedMesh) { ++skinned; skinBones = o.skeleton.bones.length; } });
  if (skinned !== 1 || gltf.animations.length !== 1) { console.log(`FAIL GLTFLoader: ${skinned} skinned meshes, ${gltf.animations.length} animations`); ++failures; }
  measure('GLTFLoader', gltf.scene, gltf.animations[0], (n) => gltf.scene.getObjectByName(n), skinBones);
} finally {
  rmSync(dir, { recursive: true, force: true });
}
process.exit(failures ? 1 : 0);
