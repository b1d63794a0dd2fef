// three.js viewer: the template mesh at its final positions, faces grouped by stage (kept / pruned
// at stage 1 / pruned at stage 2, the pruned ones ghosted), open-boundary vertices as points,
// orbit controls, lighting and a wireframe toggle. Renders on demand.

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const COLORS = {
  kept: 0x8fb8de,
  plain: 0xc9c9c9,
  stage1: 0xf28e2b,
  stage2: 0x4e79a7,
  boundary: 0xe02020,
  background: 0x1d2027,
};

export class Viewer {
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setClearColor(COLORS.background, 1);
    this.renderer.domElement.setAttribute("aria-label", "3D view of the reconstructed mesh");
    container.appendChild(this.renderer.domElement);

    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
    this.camera.position.set(1.6, 1.0, 2.4);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.6));
    const key = new THREE.DirectionalLight(0xffffff, 2.2);
    key.position.set(2, 3, 2.5);
    this.camera.add(key); // the key light follows the camera, so every side is lit
    const fill = new THREE.DirectionalLight(0xffffff, 0.6);
    fill.position.set(-3, -1, -2);
    this.scene.add(fill, this.camera);

    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = true;
    this.controls.addEventListener("change", () => this.requestRender());

    const side = THREE.DoubleSide;
    this.materials = {
      kept: new THREE.MeshStandardMaterial({ color: COLORS.kept, roughness: 0.55, metalness: 0.05, side, flatShading: false }),
      stage1: new THREE.MeshStandardMaterial({ color: COLORS.stage1, transparent: true, opacity: 0.18, depthWrite: false, side }),
      stage2: new THREE.MeshStandardMaterial({ color: COLORS.stage2, transparent: true, opacity: 0.18, depthWrite: false, side }),
      boundary: new THREE.PointsMaterial({ color: COLORS.boundary, size: 5, sizeAttenuation: false }),
    };
    this.options = { wireframe: false, byStage: true, ghosts: true, boundary: true };
    this.group = new THREE.Group();
    this.scene.add(this.group);

    this.resizeObserver = new ResizeObserver(() => this.resize());
    this.resizeObserver.observe(container);
    this.resize();
    this.pending = false;
  }

  resize() {
    const w = Math.max(1, this.container.clientWidth);
    const h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  requestRender() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      // Damping keeps emitting "change" until the motion settles.
      this.controls.update();
      this.renderer.render(this.scene, this.camera);
    });
  }

  renderNow() {
    this.controls.update();
    this.renderer.render(this.scene, this.camera);
  }

  clear() {
    for (const child of [...this.group.children]) {
      this.group.remove(child);
      child.geometry?.dispose();
    }
  }

  /**
   * Show one result: `templatePositions` (Float32Array), `templateIndices` (Uint32Array),
   * `faceStage` (Uint8Array, per template face) and `boundaryVertices` (Uint32Array, template ids).
   */
  show({ templatePositions, templateIndices, faceStage, boundaryVertices }) {
    this.clear();
    const nf = faceStage.length;
    // Faces sorted into three contiguous index ranges, one per stage, for three material groups.
    const counts = [0, 0, 0];
    for (let f = 0; f < nf; f++) counts[faceStage[f]]++;
    const starts = [0, counts[0] * 3, (counts[0] + counts[1]) * 3];
    const sorted = new Uint32Array(nf * 3);
    const cursor = starts.slice();
    for (let f = 0; f < nf; f++) {
      const s = faceStage[f];
      sorted.set(templateIndices.subarray(3 * f, 3 * f + 3), cursor[s]);
      cursor[s] += 3;
    }
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.Float32BufferAttribute(templatePositions, 3));
    geometry.setIndex(new THREE.BufferAttribute(sorted, 1));
    geometry.addGroup(starts[0], counts[0] * 3, 0);
    geometry.addGroup(starts[1], counts[1] * 3, 1);
    geometry.addGroup(starts[2], counts[2] * 3, 2);
    geometry.computeVertexNormals();
    geometry.computeBoundingSphere();
    this.mesh = new THREE.Mesh(geometry, [this.materials.kept, this.materials.stage1, this.materials.stage2]);
    this.group.add(this.mesh);

    const bpos = new Float32Array(boundaryVertices.length * 3);
    boundaryVertices.forEach((v, i) => bpos.set(templatePositions.subarray(3 * v, 3 * v + 3), 3 * i));
    const bgeo = new THREE.BufferGeometry();
    bgeo.setAttribute("position", new THREE.Float32BufferAttribute(bpos, 3));
    this.points = new THREE.Points(bgeo, this.materials.boundary);
    this.group.add(this.points);

    this.frame(geometry.boundingSphere);
    this.apply();
  }

  frame(sphere) {
    const r = Math.max(sphere.radius, 1e-3);
    const dist = r / Math.sin(THREE.MathUtils.degToRad(this.camera.fov / 2)) * 1.05;
    const dir = new THREE.Vector3(0.55, 0.35, 0.9).normalize();
    this.controls.target.copy(sphere.center);
    this.camera.position.copy(sphere.center).addScaledVector(dir, dist);
    this.camera.near = dist / 100;
    this.camera.far = dist * 10;
    this.camera.updateProjectionMatrix();
  }

  /** Update display options: { wireframe, byStage, ghosts, boundary }. */
  set(options) {
    Object.assign(this.options, options);
    this.apply();
  }

  apply() {
    const { wireframe, byStage, ghosts, boundary } = this.options;
    for (const m of [this.materials.kept, this.materials.stage1, this.materials.stage2]) {
      m.wireframe = wireframe;
      m.needsUpdate = true;
    }
    this.materials.kept.color.setHex(byStage ? COLORS.kept : COLORS.plain);
    this.materials.stage1.visible = ghosts && byStage;
    this.materials.stage2.visible = ghosts && byStage;
    if (this.points) this.points.visible = boundary;
    this.requestRender();
  }

  /** Render now and count pixels that differ from the background (for tests). */
  pixelStats() {
    this.renderNow();
    const gl = this.renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    const px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    const hex = COLORS.background; // the clear colour is written as these sRGB bytes
    const [br, bgc, bb] = [(hex >> 16) & 255, (hex >> 8) & 255, hex & 255];
    let changed = 0;
    const colours = new Set();
    for (let i = 0; i < px.length; i += 4) {
      if (Math.abs(px[i] - br) + Math.abs(px[i + 1] - bgc) + Math.abs(px[i + 2] - bb) > 12) changed++;
      if (i % 64 === 0) colours.add((px[i] << 16) | (px[i + 1] << 8) | px[i + 2]);
    }
    return { width: w, height: h, changed, fraction: changed / (w * h), colours: colours.size };
  }
}
