// The 3-D view of a plan (three.js): look-from path coloured by the worst limit ratio per
// sample, look-at path, keyframes, images and the coverage heat map (scans), the virtual
// camera's frustum at the scrubbed time and the live vehicle. Plan frame ENU (x east, y north, z up, m) maps to
// three's axes as (x, z, −y). Renders on demand (no loop), and only while shown.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { OBJLoader } from 'three/addons/loaders/OBJLoader.js';
import { PLYLoader } from 'three/addons/loaders/PLYLoader.js';
import { ratioRgb } from './feasibility.js';

const V = (p) => new THREE.Vector3(p[0], p[2], -p[1]);

/** Depth of an image's frustum as drawn, m; its horizontal and vertical fields of view, deg. */
const IMAGE_DEPTH_M = 2;
const IMAGE_HFOV_DEG = 60;
const IMAGE_VFOV_DEG = 40;

/**
 * Colour of a coverage fraction (0 uncovered … 1 every direction of the sample's
 * hemisphere seen): dark blue through teal and green to yellow, as viridis.
 */
export function coverageRgb(f) {
  const stops = [
    [0.267, 0.005, 0.329],
    [0.229, 0.322, 0.546],
    [0.128, 0.567, 0.551],
    [0.369, 0.789, 0.383],
    [0.993, 0.906, 0.144],
  ];
  const x = Math.min(Math.max(Number.isFinite(f) ? f : 0, 0), 1) * (stops.length - 1);
  const i = Math.min(Math.floor(x), stops.length - 2);
  const u = x - i;
  return stops[i].map((a, k) => a + (stops[i + 1][k] - a) * u);
}

/** The coverage heat map: a point per surface sample, coloured by its coverage fraction. */
function heatMap(coverage) {
  const pos = [];
  const col = [];
  for (const s of coverage.samples) {
    pos.push(...V(s.p).toArray());
    col.push(...coverageRgb(s.coverage_sr / coverage.max_sr));
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  g.setAttribute('color', new THREE.Float32BufferAttribute(col, 3));
  return new THREE.Points(g, new THREE.PointsMaterial({ size: 0.35, vertexColors: true }));
}

/** A small frustum per planned image (scans): apex at the camera, towards its look-at. */
function imageFrusta(images) {
  const cam = new THREE.PerspectiveCamera(IMAGE_VFOV_DEG, Math.tan((IMAGE_HFOV_DEG * Math.PI) / 360) / Math.tan((IMAGE_VFOV_DEG * Math.PI) / 360), 0.01, IMAGE_DEPTH_M);
  const pts = [];
  for (const im of images) {
    cam.position.copy(V(im.p));
    cam.lookAt(V(im.look_at));
    cam.updateMatrixWorld();
    cam.updateProjectionMatrix();
    const corners = [[-1, -1], [1, -1], [1, 1], [-1, 1]].map(([x, y]) => new THREE.Vector3(x, y, 1).unproject(cam));
    for (let k = 0; k < 4; k++) pts.push(cam.position.clone(), corners[k], corners[k], corners[(k + 1) % 4]);
  }
  const g = new THREE.BufferGeometry().setFromPoints(pts);
  return new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: 0xffd24a }));
}

export class View3D {
  constructor(container) {
    this.container = container;
    this.renderer = null;
    this.error = null;
    this.data = null;
    this.t = 0;
    this.visible = false;
  }

  /** Starts WebGL the first time the view is shown; false (with `error`) if it cannot. */
  start() {
    if (this.renderer || this.error) return !this.error;
    try {
      this.renderer = new THREE.WebGLRenderer({ antialias: true });
    } catch (e) {
      this.error = `the 3-D view needs WebGL, which this browser could not start (${e.message})`;
      return false;
    }
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color('#10161d');
    this.view = new THREE.PerspectiveCamera(50, 1, 0.1, 5000);
    this.controls = new OrbitControls(this.view, this.renderer.domElement);
    this.controls.addEventListener('change', () => this.render());
    this.scene.add(new THREE.AmbientLight(0xffffff, 0.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.2);
    sun.position.set(0.4, 1, 0.3);
    this.scene.add(sun);
    this.group = new THREE.Group();
    this.scene.add(this.group);
    // The scan's scene mesh, in the plan's frame (z up): turned into three's y-up axes.
    this.meshGroup = new THREE.Group();
    this.meshGroup.rotation.x = -Math.PI / 2;
    this.scene.add(this.meshGroup);
    if (this.mesh) this.meshGroup.add(this.mesh);
    this.virtual = new THREE.PerspectiveCamera(60, 16 / 9, 0.5, 10);
    this.helper = new THREE.CameraHelper(this.virtual);
    this.scene.add(this.virtual, this.helper);
    this.vehicleMesh = new THREE.Mesh(
      new THREE.SphereGeometry(0.8, 16, 12),
      new THREE.MeshBasicMaterial({ color: 0xff5ad2 }),
    );
    this.vehicleMesh.visible = false;
    this.scene.add(this.vehicleMesh);
    new ResizeObserver(() => this.resize()).observe(this.container);
    if (this.data) this.build();
    return true;
  }

  show(on) {
    this.visible = on;
    if (on && this.start()) {
      this.resize();
    }
  }

  resize() {
    if (!this.renderer) return;
    const w = this.container.clientWidth;
    const h = this.container.clientHeight;
    if (!w || !h) return;
    this.renderer.setSize(w, h);
    this.view.aspect = w / h;
    this.view.updateProjectionMatrix();
    this.render();
  }

  set(data) {
    this.data = data;
    if (this.renderer) this.build();
  }

  build() {
    this.group.clear();
    const { samples, worst, keyframes, images } = this.data;
    const from = [];
    const colours = [];
    samples.forEach((s, i) => {
      from.push(...V(s.p).toArray());
      colours.push(...(worst ? ratioRgb(worst[i]) : [0.9, 0.9, 0.9]));
    });
    const g1 = new THREE.BufferGeometry();
    g1.setAttribute('position', new THREE.Float32BufferAttribute(from, 3));
    g1.setAttribute('color', new THREE.Float32BufferAttribute(colours, 3));
    this.group.add(new THREE.Line(g1, new THREE.LineBasicMaterial({ vertexColors: true })));
    const g2 = new THREE.BufferGeometry().setFromPoints(samples.map((s) => V(s.look_at)));
    this.group.add(new THREE.Line(g2, new THREE.LineBasicMaterial({ color: 0x5aa9ff })));
    const kfGeo = new THREE.BoxGeometry(1, 1, 1);
    for (const k of keyframes) {
      const a = new THREE.Mesh(kfGeo, new THREE.MeshBasicMaterial({ color: 0xffffff, wireframe: true }));
      a.position.copy(V(k.look_from));
      const b = new THREE.Mesh(kfGeo, new THREE.MeshBasicMaterial({ color: 0x5aa9ff, wireframe: true }));
      b.position.copy(V(k.look_at));
      this.group.add(a, b);
    }
    if (images.length) this.group.add(imageFrusta(images));
    if (this.data.coverage) this.group.add(heatMap(this.data.coverage));
    // The ground grid and the framing of the view.
    const box = new THREE.Box3().setFromObject(this.group);
    const size = box.getSize(new THREE.Vector3());
    const centre = box.getCenter(new THREE.Vector3());
    const span = Math.max(size.x, size.z, 10);
    const grid = new THREE.GridHelper(Math.ceil(span * 1.4), 14, 0x2c3a48, 0x1f2a35);
    grid.position.set(centre.x, Math.min(0, box.min.y), centre.z);
    this.group.add(grid);
    this.controls.target.copy(centre);
    this.view.position.copy(centre).add(new THREE.Vector3(span * 0.8, span * 0.7, span * 0.9));
    this.view.far = span * 20;
    this.view.updateProjectionMatrix();
    this.controls.update();
    this.placeCamera();
  }

  /**
   * The scene of a scan: `format` `obj` (text) or `ply` (bytes, ASCII or binary) as
   * uploaded; null removes it.
   */
  setSceneMesh(format, data) {
    if (this.mesh && this.meshGroup) this.meshGroup.remove(this.mesh);
    this.mesh = null;
    if (data) {
      const material = new THREE.MeshLambertMaterial({ color: 0x8899aa, transparent: true, opacity: 0.75, side: THREE.DoubleSide });
      if (format === 'obj') {
        this.mesh = new OBJLoader().parse(new TextDecoder().decode(data));
        this.mesh.traverse((o) => {
          if (o.isMesh) o.material = material;
        });
      } else {
        const g = new PLYLoader().parse(data);
        g.computeVertexNormals();
        this.mesh = new THREE.Mesh(g, material);
      }
      if (this.meshGroup) this.meshGroup.add(this.mesh);
    }
    this.render();
  }

  setTime(t) {
    this.t = t;
    if (this.renderer && this.data) this.placeCamera();
  }

  placeCamera() {
    const s = this.data.at(this.t);
    if (!s) return;
    const p = V(s.p);
    const l = V(s.look_at);
    this.virtual.position.copy(p);
    this.virtual.far = Math.max(p.distanceTo(l), 2);
    this.virtual.fov = this.data.vfov_deg || 40;
    this.virtual.lookAt(l);
    this.virtual.updateProjectionMatrix();
    this.virtual.updateMatrixWorld();
    this.helper.update();
    this.render();
  }

  setVehicle(p) {
    if (!this.renderer) return;
    this.vehicleMesh.visible = !!p;
    if (p) this.vehicleMesh.position.copy(V(p));
    this.render();
  }

  render() {
    if (this.renderer && this.visible) this.renderer.render(this.scene, this.view);
  }
}
