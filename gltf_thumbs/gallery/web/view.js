/* gltf-thumbs view.js: our renderer's camera, lights and look in three.js.
 *
 * A classic script (no ES module: Chromium refuses modules from file://), on
 * top of vendor/three.bundle.js (window.GT3). It sets window.GTView.
 *
 * The numbers and formulas are those of gltf_thumbs/renderer/draw.py, so a view here
 * matches a pyrender frame of the same azimuth and elevation (checked by
 * tests/test_viewers.py against pyrender within a stated tolerance):
 * - +Y up; azimuth 0 looks from +Z toward -Z; camera basis right/up/back;
 * - perspective camera, 30 deg vertical field of view, at the one distance at
 *   which the 8 corners of the framing box (root extras.gltf_thumbs.bounds)
 *   stay inside the image with a 4% margin over 72 azimuths (cameraDistance);
 *   near/far = distance -/+ 1.8 x the box's half diagonal;
 * - key light turned (-35 deg yaw, 35 deg pitch) and fill light (50, 10) from
 *   the view axis, turning with the camera; ambient 0.35 (pyrender adds
 *   ambient x albedo, three.js ambient x albedo / pi, hence the factor pi);
 * - every part's glb base colour with roughness 0.75, metalness 0, double
 *   sided (pyrender's material in renderer/draw.py), sRGB output, no tone mapping.
 * - like the renderer, each LOD is drawn as one mesh: GLTFLoader's parts (its
 *   strips already turned into triangle lists) are merged, with node
 *   transforms applied and each part's colour as a vertex colour, under one
 *   material shared by every model on the page. A 100-model gallery drew 700
 *   meshes with 700 materials before, 100 with 1 after.
 * The camera math (DEFAULTS, basis, cameraDistance) needs no three.js: the
 * gallery's worker loads this file without it, for glview.js (plain WebGL).
 * Not reproduced: the renderer's dark part outlines (a second pass); the
 * tests leave the outline pixels out of the colour comparison.
 */
(function (global) {
  "use strict";
  const T = global.GT3;
  const DEG = Math.PI / 180;
  const DEFAULTS = Object.freeze({
    yfov: 30, margin: 0.04, elevation: 20, azimuth: 30,
    ambient: 0.35, key_light: 2.4, fill_light: 0.9, roughness: 0.75, metallic: 0,
  });

  function basis(az, el) {
    const a = az * DEG, e = el * DEG;
    const back = [Math.sin(a) * Math.cos(e), Math.sin(e), Math.cos(a) * Math.cos(e)];
    const right = [Math.cos(a), 0, -Math.sin(a)];
    const up = [ // back x right
      back[1] * right[2] - back[2] * right[1],
      back[2] * right[0] - back[0] * right[2],
      back[0] * right[1] - back[1] * right[0],
    ];
    return { right, up, back };
  }

  const dot = (p, q) => p[0] * q[0] + p[1] * q[1] + p[2] * q[2];

  /** Distance from the box centre at which the box fits every azimuth (render.camera_distance). */
  function cameraDistance(bounds, elevation, opts) {
    const o = Object.assign({}, DEFAULTS, opts || {});
    const c = [0, 1, 2].map((i) => (bounds[0][i] + bounds[1][i]) / 2);
    const corners = [];
    for (const i of [0, 1]) for (const j of [0, 1]) for (const k of [0, 1]) {
      corners.push([bounds[i][0] - c[0], bounds[j][1] - c[1], bounds[k][2] - c[2]]);
    }
    const t = Math.tan((o.yfov * DEG) / 2) * (1 - o.margin);
    let d = 0;
    for (let az = 0; az < 360; az += 5) {
      const b = basis(az, elevation);
      for (const p of corners) {
        const x = dot(p, b.right), y = dot(p, b.up), z = dot(p, b.back);
        d = Math.max(d, z + Math.max(Math.abs(x), Math.abs(y)) / t);
      }
    }
    return Math.max(d, 1e-6);
  }

  function makeRenderer(canvas, extra) {
    const r = new T.WebGLRenderer(Object.assign({ canvas, antialias: true, alpha: true }, extra || {}));
    r.outputColorSpace = T.SRGBColorSpace;
    r.toneMapping = T.NoToneMapping;
    r.setClearColor(0xffffff, 0);
    return r;
  }

  function parseGlb(buffer) {
    return new Promise((resolve, reject) => new T.GLTFLoader().parse(buffer, "", resolve, reject));
  }

  /** One model: every LOD scene of a parsed glb, a camera and lights (renderer/draw.py's). */
  class ThumbView {
    constructor(gltf, opts) {
      this.opts = Object.assign({}, DEFAULTS, opts || {});
      const ext = (gltf.parser.json.extras || {}).gltf_thumbs || {};
      this.lods = gltf.scenes.map((s, i) => ({
        name: s.name || "scene" + i, root: s,
        budget: ((gltf.parser.json.scenes[i].extras || {}).gltf_thumbs || {}).budget,
      }));
      this.bounds = this.opts.bounds || ext.bounds || boundsOf(gltf.scenes);
      const b = this.bounds;
      this.center = new T.Vector3((b[0][0] + b[1][0]) / 2, (b[0][1] + b[1][1]) / 2, (b[0][2] + b[1][2]) / 2);
      this.radius = 0.5 * Math.hypot(b[1][0] - b[0][0], b[1][1] - b[0][1], b[1][2] - b[0][2]) || 1;
      const o = this.opts;
      const material = sharedMaterial(o);
      for (const lod of this.lods) {
        lod.root = mergeLod(lod.root, material);
      }
      this.scene = new T.Scene();
      this.camera = new T.PerspectiveCamera(o.yfov, 1, 0.01, 100);
      this.scene.add(new T.AmbientLight(0xffffff, o.ambient * Math.PI));
      this.key = new T.DirectionalLight(0xffffff, o.key_light);
      this.fill = new T.DirectionalLight(0xffffff, o.fill_light);
      for (const l of [this.key, this.fill]) { this.scene.add(l); this.scene.add(l.target); }
      this.distances = new Map();
      this.shown = null;
      const first = this.lods[gltf.parser.json.scene || 0] || this.lods[0];
      this.setLod(first.name);
      this.setView(o.azimuth, o.elevation);
    }

    lodNames() { return this.lods.map((l) => l.name); }

    setLod(name) {
      const lod = findLod(this.lods, name);
      if (this.shown) this.scene.remove(this.shown.root);
      this.scene.add(lod.root);
      this.shown = lod;
      return lod.name;
    }

    setView(azimuth, elevation) {
      const d = aim(this, azimuth, elevation);
      const { right, up, back } = basis(this.azimuth, this.elevation);
      const v = (a) => new T.Vector3(a[0], a[1], a[2]);
      const cam = this.camera;
      cam.position.copy(this.center).addScaledVector(v(back), d);
      cam.quaternion.setFromRotationMatrix(new T.Matrix4().makeBasis(v(right), v(up), v(back)));
      cam.near = Math.max(d - 1.8 * this.radius, d * 1e-3);
      cam.far = d + 1.8 * this.radius;
      cam.updateProjectionMatrix();
      cam.updateMatrixWorld(true);
      placeLight(this.key, this.center, this.radius, right, up, back, -35, 35);
      placeLight(this.fill, this.center, this.radius, right, up, back, 50, 10);
    }
  }

  const materials = new Map();
  function sharedMaterial(o) {
    const key = [o.roughness, o.metallic].join();
    if (!materials.has(key)) {
      materials.set(key, new T.MeshStandardMaterial({
        color: 0xffffff, vertexColors: true, roughness: o.roughness, metalness: o.metallic,
        side: T.DoubleSide,
      }));
    }
    return materials.get(key);
  }

  /** One mesh of a LOD scene: world-space positions and normals, part colours per vertex. */
  function mergeLod(root, material) {
    root.updateMatrixWorld(true);
    const meshes = [];
    root.traverse((m) => { if (m.isMesh && m.geometry.attributes.position) meshes.push(m); });
    // an InstancedMesh (EXT_mesh_gpu_instancing) is one part per instance: its mesh under
    // matrixWorld x instanceMatrix, tinted by instanceColor (as three.js draws it)
    const parts = [];
    for (const m of meshes) {
      if (!m.isInstancedMesh) { parts.push({ geometry: m.geometry, matrixWorld: m.matrixWorld, color: m.material.color }); continue; }
      for (let k = 0; k < m.count; k++) {
        const w = new T.Matrix4(), c = m.material.color.clone();
        m.getMatrixAt(k, w);
        w.premultiply(m.matrixWorld);
        const ic = m.instanceColor; // getX/Y/Z undo the normalization of uint8 colours
        if (ic) c.multiply(new T.Color(ic.getX(k), ic.getY(k), ic.getZ(k)));
        parts.push({ geometry: m.geometry, matrixWorld: w, color: c });
      }
    }
    let nv = 0, ni = 0;
    for (const m of parts) {
      nv += m.geometry.attributes.position.count;
      ni += m.geometry.index ? m.geometry.index.count : m.geometry.attributes.position.count;
    }
    const pos = new Float32Array(nv * 3), nrm = new Float32Array(nv * 3), col = new Float32Array(nv * 3);
    const idx = nv > 65535 ? new Uint32Array(ni) : new Uint16Array(ni);
    const p = new T.Vector3(), nm = new T.Matrix3();
    let v0 = 0, i0 = 0;
    for (const m of parts) {
      const g = m.geometry, P = g.attributes.position, N = g.attributes.normal;
      nm.getNormalMatrix(m.matrixWorld);
      const c = m.color, C = g.attributes.color; // COLOR_0 (our small baked files) times the material's
      for (let i = 0; i < P.count; i++) {
        p.fromBufferAttribute(P, i).applyMatrix4(m.matrixWorld);
        pos[3 * (v0 + i)] = p.x; pos[3 * (v0 + i) + 1] = p.y; pos[3 * (v0 + i) + 2] = p.z;
        if (N) {
          p.fromBufferAttribute(N, i).applyMatrix3(nm).normalize();
          nrm[3 * (v0 + i)] = p.x; nrm[3 * (v0 + i) + 1] = p.y; nrm[3 * (v0 + i) + 2] = p.z;
        }
        col[3 * (v0 + i)] = c.r; col[3 * (v0 + i) + 1] = c.g; col[3 * (v0 + i) + 2] = c.b;
        if (C) { col[3 * (v0 + i)] *= C.getX(i); col[3 * (v0 + i) + 1] *= C.getY(i); col[3 * (v0 + i) + 2] *= C.getZ(i); }
      }
      if (g.index) {
        const ix = g.index.array;
        for (let k = 0; k < ix.length; k++) idx[i0 + k] = ix[k] + v0;
        i0 += ix.length;
      } else {
        for (let k = 0; k < P.count; k++) idx[i0 + k] = v0 + k;
        i0 += P.count;
      }
      v0 += P.count;
      g.dispose();
    }
    const geo = new T.BufferGeometry();
    geo.setAttribute("position", new T.BufferAttribute(pos, 3));
    geo.setAttribute("normal", new T.BufferAttribute(nrm, 3));
    geo.setAttribute("color", new T.BufferAttribute(col, 3));
    geo.setIndex(new T.BufferAttribute(idx, 1));
    const mesh = new T.Mesh(geo, material);
    mesh.name = root.name;
    mesh.userData.parts = parts.length;
    const group = new T.Group();
    group.name = root.name;
    group.add(mesh);
    return group;
  }

  /* render._light_pose: rotation = camera R . Ry(yaw) . Rx(pitch); the light shines
   * along -(its local +Z) = -(right sy cp + up sp + back cy cp). */
  function placeLight(light, center, radius, right, up, back, yaw, pitch) {
    const cy = Math.cos(yaw * DEG), sy = Math.sin(yaw * DEG);
    const cp = Math.cos(pitch * DEG), sp = Math.sin(pitch * DEG);
    const z = [0, 1, 2].map((i) => right[i] * sy * cp + up[i] * sp + back[i] * cy * cp);
    light.target.position.copy(center);
    light.position.set(center.x + z[0] * radius, center.y + z[1] * radius, center.z + z[2] * radius);
    light.updateMatrixWorld(true);
    light.target.updateMatrixWorld(true);
  }

  function boundsOf(scenes) {
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const p = new T.Vector3();
    for (const s of scenes) {
      s.updateMatrixWorld(true);
      s.traverse((m) => {
        if (!m.isMesh) return;
        const pos = m.geometry.attributes.position;
        for (let i = 0; i < pos.count; i++) {
          p.fromBufferAttribute(pos, i).applyMatrix4(m.matrixWorld);
          for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p.getComponent(k)); hi[k] = Math.max(hi[k], p.getComponent(k)); }
        }
      });
    }
    return [lo, hi];
  }

  function base64ToBuffer(b64) {
    const s = atob(b64);
    const out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out.buffer;
  }

  /** The LOD of ``lods`` named ``name`` ("lod20") or of budget ``name`` (20). */
  function findLod(lods, name) {
    const lod = lods.find((l) => l.name === name || String(l.budget) === String(name));
    if (!lod) throw new Error("no LOD " + name);
    return lod;
  }

  /** Set ``view.azimuth`` (0-360) and ``view.elevation`` (clamped to +-89 deg); returns the
   *  camera distance of that elevation, kept in ``view.distances`` (ThumbView and GLView). */
  function aim(view, azimuth, elevation) {
    view.azimuth = ((azimuth % 360) + 360) % 360;
    view.elevation = Math.max(-89, Math.min(89, elevation));
    const key = view.elevation.toFixed(3);
    if (!view.distances.has(key)) view.distances.set(key, cameraDistance(view.bounds, view.elevation, view.opts));
    return view.distances.get(key);
  }

  global.GTView = { DEFAULTS, basis, cameraDistance, findLod, aim, makeRenderer, parseGlb, ThumbView, base64ToBuffer, revision: T ? T.REVISION : null };
})(typeof window !== "undefined" ? window : self); // a page, or the gallery's worker
