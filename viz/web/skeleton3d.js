// What the viewer and the live page draw alike (bundled into both by esbuild): the lights and
// a skeleton figure, a sphere per joint (a larger one for the head) and a cylinder per bone.
import * as THREE from 'three';

const jointGeo = new THREE.SphereGeometry(0.035, 12, 8);
const headGeo = new THREE.SphereGeometry(0.08, 16, 12);
const boneGeo = new THREE.CylinderGeometry(0.022, 0.022, 1, 8);

export function addLights(scene) {
  scene.background = new THREE.Color(0xfafaf8);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x888880, 2.0));
  const sun = new THREE.DirectionalLight(0xffffff, 1.5);
  sun.position.set(2, 5, 3);
  scene.add(sun);
}

// A figure of joints `names` and bones [[child, parent], ...] in `color`; pose(values, offset)
// places joint j at values[offset + 3j .. offset + 3j + 2].
export function figure(color, names, bones) {
  const mat = new THREE.MeshStandardMaterial({ color, roughness: 0.6 });
  const group = new THREE.Group();
  const joints = names.map((n) => {
    const m = new THREE.Mesh(n.toLowerCase() === 'head' ? headGeo : jointGeo, mat);
    group.add(m);
    return m;
  });
  const sticks = bones.map(() => { const m = new THREE.Mesh(boneGeo, mat); group.add(m); return m; });
  const a = new THREE.Vector3(), b = new THREE.Vector3(), yAxis = new THREE.Vector3(0, 1, 0);
  return {
    group,
    pose(v, o = 0) {
      joints.forEach((m, j) => m.position.set(v[o + 3 * j], v[o + 3 * j + 1], v[o + 3 * j + 2]));
      bones.forEach(([c, p], i) => {
        a.set(v[o + 3 * c], v[o + 3 * c + 1], v[o + 3 * c + 2]);
        b.set(v[o + 3 * p], v[o + 3 * p + 1], v[o + 3 * p + 2]);
        const m = sticks[i], len = a.distanceTo(b);
        m.position.copy(a).add(b).multiplyScalar(0.5);
        m.scale.set(1, Math.max(len, 1e-4), 1);
        if (len > 1e-6) m.quaternion.setFromUnitVectors(yAxis, b.sub(a).normalize());
      });
    },
  };
}
