/* gltf-thumbs glview.js: the gallery worker's 3D views in plain WebGL 2, without three.js.
 *
 * A classic script after view.js (whose camera math, GTView.basis and
 * GTView.cameraDistance, works without three.js); sets GTGL. It draws what
 * view.js' ThumbView draws, the same way (same camera, framing, near/far,
 * lights, material and sRGB output), so the gallery's 3D cells keep
 * matching our renderer's posters:
 * - glb reading (parseGlb, lodMeshes): the JSON and BIN chunks; every scene
 *   is one LOD; node transforms (matrix or TRS) are applied down the tree;
 *   accessors are read generically (bufferView byteOffset + byteStride,
 *   accessor byteOffset, componentType, normalized), so quantized int16/int8
 *   attributes (KHR_mesh_quantization, dequantized by the LOD root node's
 *   translation and scale), interleaved or shared vertex accessors and
 *   per-part index accessors all read alike; modes 4 (triangles), 5 (strips,
 *   three.js' toTrianglesDrawMode order) and 6 (fans) become one triangle
 *   list per LOD with world-space positions, normals (inverse-transpose of
 *   the node matrix) and the part's baseColorFactor (times COLOR_0) per vertex (one draw
 *   call per model, like view.js' mergeLod). Degenerate strip triangles are
 *   dropped. EXT_mesh_gpu_instancing (our instanced glbs) is expanded on
 *   load: each instance is its node's mesh under T * R * S, tinted by its
 *   _COLOR_0. No textures, no skins, no morph targets: our glbs have none.
 * - shading (FRAGMENT): three.js r187 MeshStandardMaterial as view.js sets
 *   it up (roughness 0.75, metalness 0, double sided, vertex colours, one
 *   ambient and two directional lights, no environment map, NoToneMapping,
 *   sRGB output): GGX specular with Smith-correlated visibility and Schlick
 *   Fresnel (F0 0.04), Lambert diffuse times (1 - F), the multi-scattering
 *   energy compensation of direct specular, ambient times the diffuse albedo
 *   times (1 - single - multi scattering), roughness raised by the normal's
 *   screen derivatives. One departure: three.js reads the DFG term from its
 *   LUT texture; here it is Karis' analytic fit (the one three.js used before
 *   the LUT), a term of a few per cent of the ambient light.
 *   tests/test_gallery.py compares this against view.js + three.js pixel by
 *   pixel on the same glb and view.
 * Why not three.js in the worker (the gallery's default before): its bundle
 * is 620 KB (540 KB without GLTFLoader), which the page has to hand to the
 * worker as a string and the worker has to compile; its renderer queries
 * dozens of GL parameters and extensions and compiles a 1,000-line program
 * before the first frame, each a round trip to the GPU process. This file
 * is ~15 KB and compiles a 60-line program (bench numbers: docs/decisions/gallery.md).
 */
(function (global) {
  "use strict";
  const V = global.GTView;
  const COMPONENTS = { 5120: Int8Array, 5121: Uint8Array, 5122: Int16Array, 5123: Uint16Array,
                       5125: Uint32Array, 5126: Float32Array };
  const NORM = { 5120: 127, 5121: 255, 5122: 32767, 5123: 65535 };
  const WIDTH = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4, MAT2: 4, MAT3: 9, MAT4: 16 };

  /** {json, bin}: the glb's JSON chunk (parsed) and BIN chunk (a Uint8Array view). */
  function parseGlb(buffer) {
    const dv = new DataView(buffer);
    if (buffer.byteLength < 20 || dv.getUint32(0, true) !== 0x46546c67) throw new Error("not a glb");
    const length = Math.min(dv.getUint32(8, true), buffer.byteLength);
    let off = 12, json = null, bin = null;
    while (off + 8 <= length) {
      const len = dv.getUint32(off, true), type = dv.getUint32(off + 4, true), start = off + 8;
      if (start + len > length) throw new Error("glb chunk runs past the end");
      if (type === 0x4e4f534a && json === null) json = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, start, len)));
      else if (type === 0x004e4942 && bin === null) bin = new Uint8Array(buffer, start, len);
      off = start + len;
    }
    if (!json) throw new Error("glb without a JSON chunk");
    return { json, bin };
  }

  /** Accessor i as a flat array of count x width numbers (Float32Array, normalized applied,
   *  or the integer type itself with asInt, for indices). */
  function readAccessor(g, i, asInt) {
    const a = g.json.accessors[i];
    if (!a) throw new Error("no accessor " + i);
    const W = WIDTH[a.type], C = COMPONENTS[a.componentType];
    if (!W || !C) throw new Error("accessor " + i + ": unsupported " + a.type + "/" + a.componentType);
    if (a.sparse) throw new Error("accessor " + i + ": sparse accessors are not supported");
    const n = a.count * W;
    const out = asInt ? new Uint32Array(n) : new Float32Array(n);
    if (a.bufferView === undefined) return out; // all zeros (glTF 3.6.2.2)
    const bv = g.json.bufferViews[a.bufferView];
    if ((bv.buffer || 0) !== 0 || !g.bin) throw new Error("accessor " + i + ": data outside the glb's BIN chunk");
    const size = C.BYTES_PER_ELEMENT, stride = bv.byteStride || size * W;
    const base = g.bin.byteOffset + (bv.byteOffset || 0) + (a.byteOffset || 0);
    const end = base + (a.count - 1) * stride + size * W;
    if (a.count > 0 && end > g.bin.byteOffset + g.bin.byteLength) throw new Error("accessor " + i + " runs past the BIN chunk");
    const scale = a.normalized && NORM[a.componentType] ? 1 / NORM[a.componentType] : 0;
    if (base % size === 0 && stride % size === 0) {
      const src = new C(g.bin.buffer, base, a.count ? (end - base) / size : 0), step = stride / size;
      for (let k = 0, o = 0; k < a.count; k++) {
        const s = k * step;
        for (let j = 0; j < W; j++) out[o++] = src[s + j];
      }
    } else { // unaligned (not valid glTF for these types, but cheap to allow)
      const dv = new DataView(g.bin.buffer), get = {
        5120: (p) => dv.getInt8(p), 5121: (p) => dv.getUint8(p), 5122: (p) => dv.getInt16(p, true),
        5123: (p) => dv.getUint16(p, true), 5125: (p) => dv.getUint32(p, true), 5126: (p) => dv.getFloat32(p, true),
      }[a.componentType];
      for (let k = 0, o = 0; k < a.count; k++) for (let j = 0; j < W; j++) out[o++] = get(base + k * stride + j * size);
    }
    if (scale) for (let k = 0; k < n; k++) out[k] = Math.max(out[k] * scale, -1);
    return out;
  }

  // ---- 4 x 4 column-major matrices ----
  function mul(a, b) {
    const o = new Float64Array(16);
    for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
      o[c * 4 + r] = a[r] * b[c * 4] + a[4 + r] * b[c * 4 + 1] + a[8 + r] * b[c * 4 + 2] + a[12 + r] * b[c * 4 + 3];
    }
    return o;
  }
  function localMatrix(node) {
    if (node.matrix) return Float64Array.from(node.matrix);
    const [tx, ty, tz] = node.translation || [0, 0, 0], [x, y, z, w] = node.rotation || [0, 0, 0, 1];
    const [sx, sy, sz] = node.scale || [1, 1, 1];
    return Float64Array.of(
      (1 - 2 * (y * y + z * z)) * sx, 2 * (x * y + z * w) * sx, 2 * (x * z - y * w) * sx, 0,
      2 * (x * y - z * w) * sy, (1 - 2 * (x * x + z * z)) * sy, 2 * (y * z + x * w) * sy, 0,
      2 * (x * z + y * w) * sz, 2 * (y * z - x * w) * sz, (1 - 2 * (x * x + y * y)) * sz, 0,
      tx, ty, tz, 1);
  }
  /** The inverse transpose of m's upper 3 x 3 (row-major 9), for normals. */
  function normalMatrix(m) {
    const a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6], i = m[10];
    const A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
    const det = a * A + b * B + c * C || 1e-30;
    // cofactor matrix / det = inverse transpose
    return [A / det, B / det, C / det,
            -(b * i - c * h) / det, (a * i - c * g) / det, -(a * h - b * g) / det,
            (b * f - c * e) / det, -(a * f - c * d) / det, (a * e - b * d) / det];
  }

  /** Every scene of the glb as one triangle list: [{name, budget, positions, normals, colors,
   *  indices, parts}], positions/normals/colors (n, 3) float32 in world space, indices uint16/32. */
  function lodMeshes(g) {
    const J = g.json, cache = new Map();
    const attr = (i, asInt) => { const k = i + (asInt ? "i" : "f"); if (!cache.has(k)) cache.set(k, readAccessor(g, i, asInt)); return cache.get(k); };
    return (J.scenes || []).map((scene, si) => {
      const items = [];
      const walk = (ni, parent) => {
        const node = J.nodes[ni], m = mul(parent, localMatrix(node));
        if (node.mesh !== undefined) {
          for (const [im, tint] of instances(node, attr)) {
            for (const p of J.meshes[node.mesh].primitives) items.push([p, im ? mul(m, im) : m, tint]);
          }
        }
        for (const c of node.children || []) walk(c, m);
      };
      const I = Float64Array.of(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1);
      for (const ni of scene.nodes || []) walk(ni, I);
      const chunks = [];
      let nv = 0, nt = 0;
      for (const [p, m, tint] of items) {
        const mode = p.mode === undefined ? 4 : p.mode;
        if ((mode !== 4 && mode !== 5 && mode !== 6) || p.attributes.POSITION === undefined) continue;
        const P = attr(p.attributes.POSITION), count = P.length / 3;
        const N = p.attributes.NORMAL !== undefined ? attr(p.attributes.NORMAL) : null;
        const C = p.attributes.COLOR_0 !== undefined ? attr(p.attributes.COLOR_0) : null; // times the material's
        const ix = p.indices !== undefined ? attr(p.indices, true) : null;
        const tris = triangles(ix, ix ? ix.length : count, mode);
        const mat = J.materials && p.material !== undefined ? J.materials[p.material] : null;
        const f0 = (mat && mat.pbrMetallicRoughness && mat.pbrMetallicRoughness.baseColorFactor) || [1, 1, 1, 1];
        const f = tint ? f0.map((v, k) => (k < 3 ? v * tint[k] : v)) : f0;
        // a part's vertices: only those its indices use (a shared LOD accessor holds every part's)
        chunks.push({ P, N, C, tris, m, color: f, count });
        nt += tris.length / 3;
      }
      const remap = chunks.map((c) => compact(c));
      for (const r of remap) nv += r.used.length;
      const positions = new Float32Array(nv * 3), normals = new Float32Array(nv * 3), colors = new Float32Array(nv * 3);
      const indices = nv > 65535 ? new Uint32Array(nt * 3) : new Uint16Array(nt * 3);
      let v0 = 0, i0 = 0;
      chunks.forEach((c, k) => {
        const { used, local } = remap[k], m = c.m, nm = normalMatrix(m);
        for (let u = 0; u < used.length; u++) {
          const s = used[u] * 3, o = (v0 + u) * 3, x = c.P[s], y = c.P[s + 1], z = c.P[s + 2];
          positions[o] = m[0] * x + m[4] * y + m[8] * z + m[12];
          positions[o + 1] = m[1] * x + m[5] * y + m[9] * z + m[13];
          positions[o + 2] = m[2] * x + m[6] * y + m[10] * z + m[14];
          if (c.N) {
            const a = c.N[s], b = c.N[s + 1], d = c.N[s + 2];
            const nx = nm[0] * a + nm[1] * b + nm[2] * d, ny = nm[3] * a + nm[4] * b + nm[5] * d, nz = nm[6] * a + nm[7] * b + nm[8] * d;
            const l = Math.hypot(nx, ny, nz) || 1;
            normals[o] = nx / l; normals[o + 1] = ny / l; normals[o + 2] = nz / l;
          }
          colors[o] = c.color[0]; colors[o + 1] = c.color[1]; colors[o + 2] = c.color[2];
          if (c.C) { const w = c.C.length / c.count, q = used[u] * w; colors[o] *= c.C[q]; colors[o + 1] *= c.C[q + 1]; colors[o + 2] *= c.C[q + 2]; }
        }
        for (let t = 0; t < c.tris.length; t++) indices[i0 + t] = v0 + local[c.tris[t]];
        if (!c.N) faceNormals(positions, normals, indices, i0, c.tris.length, v0, used.length);
        v0 += used.length;
        i0 += c.tris.length;
      });
      const ext = (scene.extras || {}).gltf_thumbs || {};
      return { name: scene.name || "scene" + si, budget: ext.budget, positions, normals, colors, indices, parts: chunks.length };
    });
  }

  /** EXT_mesh_gpu_instancing: [instance matrix, RGB tint] per instance of the node
   *  (T * R * S, under the node's own matrix; _COLOR_0 tints the material as three.js'
   *  instanceColor does), or one [null, null] for a node without instances. */
  function instances(node, attr) {
    const ext = node.extensions && node.extensions.EXT_mesh_gpu_instancing;
    if (!ext || !ext.attributes) return [[null, null]];
    const A = ext.attributes, get = (k) => (A[k] !== undefined ? attr(A[k]) : null);
    const T = get("TRANSLATION"), R = get("ROTATION"), S = get("SCALE"), C = get("_COLOR_0");
    const n = (T && T.length / 3) || (R && R.length / 4) || (S && S.length / 3) || 0;
    const cw = C && n ? C.length / n : 3, out = [];
    for (let i = 0; i < n; i++) {
      let q = R ? Array.from(R.subarray(i * 4, i * 4 + 4)) : [0, 0, 0, 1];
      const l = Math.hypot(...q) || 1;
      q = q.map((v) => v / l);
      out.push([localMatrix({
        translation: T ? Array.from(T.subarray(i * 3, i * 3 + 3)) : undefined, rotation: q,
        scale: S ? Array.from(S.subarray(i * 3, i * 3 + 3)) : undefined,
      }), C ? Array.from(C.subarray(i * cw, i * cw + 3)) : null]);
    }
    return out;
  }

  /** Triangle list (vertex numbers) of a primitive; strips in three.js' order, degenerates dropped. */
  function triangles(ix, n, mode) {
    const at = ix ? (k) => ix[k] : (k) => k;
    const out = [];
    if (mode === 4) { for (let k = 0; k + 2 < n; k += 3) push(out, at(k), at(k + 1), at(k + 2)); }
    else if (mode === 5) {
      for (let k = 0; k + 2 < n; k++) {
        if (k % 2 === 0) push(out, at(k), at(k + 1), at(k + 2));
        else push(out, at(k + 2), at(k + 1), at(k));
      }
    } else { for (let k = 1; k + 1 < n; k++) push(out, at(0), at(k), at(k + 1)); }
    return Uint32Array.from(out);
  }
  function push(out, a, b, c) { if (a !== b && b !== c && a !== c) out.push(a, b, c); }

  /** The vertices a triangle list uses, in first-use order, and old number -> new number. */
  function compact(c) {
    const local = new Map(), used = [];
    for (let t = 0; t < c.tris.length; t++) {
      const v = c.tris[t];
      if (v >= c.count) throw new Error("index " + v + " past its " + c.count + " vertices");
      if (!local.has(v)) { local.set(v, used.length); used.push(v); }
    }
    const arr = new Uint32Array(c.count);
    for (const [v, k] of local) arr[v] = k;
    return { used, local: arr };
  }

  /** Area-weighted vertex normals for a part that has none. */
  function faceNormals(P, N, idx, i0, n, v0, nv) {
    for (let t = i0; t < i0 + n; t += 3) {
      const a = idx[t] * 3, b = idx[t + 1] * 3, c = idx[t + 2] * 3;
      const ux = P[b] - P[a], uy = P[b + 1] - P[a + 1], uz = P[b + 2] - P[a + 2];
      const wx = P[c] - P[a], wy = P[c + 1] - P[a + 1], wz = P[c + 2] - P[a + 2];
      const nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;
      for (const v of [a, b, c]) { N[v] += nx; N[v + 1] += ny; N[v + 2] += nz; }
    }
    for (let v = v0 * 3; v < (v0 + nv) * 3; v += 3) {
      const l = Math.hypot(N[v], N[v + 1], N[v + 2]) || 1;
      N[v] /= l; N[v + 1] /= l; N[v + 2] /= l;
    }
  }

  const VERTEX = `#version 300 es
in vec3 position; in vec3 normal; in vec3 color;
uniform mat4 viewProj;
out vec3 vPos; out vec3 vNormal; out vec3 vColor;
void main() { vPos = position; vNormal = normal; vColor = color; gl_Position = viewProj * vec4(position, 1.0); }`;

  const FRAGMENT = `#version 300 es
precision highp float;
in vec3 vPos; in vec3 vNormal; in vec3 vColor;
uniform vec3 eye, keyDir, fillDir, keyColor, fillColor, ambient;
uniform float roughness;
out vec4 fragColor;
const float RECIPROCAL_PI = 0.3183098861837907;
float sat(float x) { return clamp(x, 0.0, 1.0); }
vec3 F_Schlick(vec3 f0, float f90, float dotVH) {
  float f = exp2((-5.55473 * dotVH - 6.98316) * dotVH);
  return f0 * (1.0 - f) + f90 * f;
}
float V_GGX(float alpha, float NL, float NV) {
  float a2 = alpha * alpha;
  float gv = NL * sqrt(a2 + (1.0 - a2) * NV * NV), gl = NV * sqrt(a2 + (1.0 - a2) * NL * NL);
  return 0.5 / max(gv + gl, 1e-6);
}
float D_GGX(float alpha, float NH) {
  float a2 = alpha * alpha, d = NH * NH * (a2 - 1.0) + 1.0;
  return RECIPROCAL_PI * a2 / (d * d);
}
vec2 DFG(float NV, float rough) { // Karis' fit (three.js' DFGApprox before its LUT)
  vec4 r = rough * vec4(-1.0, -0.0275, -0.572, 0.022) + vec4(1.0, 0.0425, 1.04, -0.04);
  float a004 = min(r.x * r.x, exp2(-9.28 * NV)) * r.x + r.y;
  return vec2(-1.04, 1.04) * a004 + r.zw;
}
vec3 direct(vec3 L, vec3 light, vec3 N, vec3 V, vec3 albedo, float rough, vec3 msc) {
  float NL = sat(dot(N, L));
  vec3 H = normalize(L + V);
  float NV = sat(dot(N, V)), NH = sat(dot(N, H)), VH = sat(dot(V, H)), alpha = rough * rough;
  vec3 F = F_Schlick(vec3(0.04), 1.0, VH);
  vec3 irradiance = NL * light;
  return irradiance * F * (V_GGX(alpha, NL, NV) * D_GGX(alpha, NH)) * msc
       + irradiance * albedo * RECIPROCAL_PI * (1.0 - F);
}
void main() {
  vec3 N = normalize(vNormal) * (gl_FrontFacing ? 1.0 : -1.0);
  vec3 dxy = max(abs(dFdx(N)), abs(dFdy(N)));
  float rough = min(max(roughness, 0.045) + max(max(dxy.x, dxy.y), dxy.z), 1.0);
  vec3 V = normalize(eye - vPos);
  vec2 dfg = DFG(sat(dot(N, V)), rough);
  vec3 msc = vec3(1.0 + 0.04 * (1.0 / (dfg.x + dfg.y) - 1.0));
  vec3 c = direct(keyDir, keyColor, N, V, vColor, rough, msc) + direct(fillDir, fillColor, N, V, vColor, rough, msc);
  vec3 FssEss = vec3(0.04) * dfg.x + dfg.y;
  float Ems = 1.0 - (dfg.x + dfg.y);
  vec3 Favg = vec3(0.04) + (1.0 - vec3(0.04)) * 0.047619;
  vec3 Fms = FssEss * Favg / (1.0 - Ems * Favg);
  c += ambient * vColor * RECIPROCAL_PI * (1.0 - FssEss - Fms * Ems);
  vec3 s = mix(pow(c, vec3(0.41666)) * 1.055 - vec3(0.055), c * 12.92, vec3(lessThanEqual(c, vec3(0.0031308))));
  fragColor = vec4(s, 1.0);
}`;

  /** One WebGL 2 context (on an OffscreenCanvas or canvas) that draws ThumbGL views. */
  class Renderer {
    constructor(canvas) {
      this.canvas = canvas;
      const gl = canvas.getContext("webgl2", { antialias: true, alpha: false, depth: true, premultipliedAlpha: false,
                                               preserveDrawingBuffer: false, powerPreference: "low-power" });
      if (!gl) throw new Error("no WebGL 2");
      this.gl = gl;
      const prog = gl.createProgram(), shaders = [];
      for (const [type, src] of [[gl.VERTEX_SHADER, VERTEX], [gl.FRAGMENT_SHADER, FRAGMENT]]) {
        const sh = gl.createShader(type);
        gl.shaderSource(sh, src);
        gl.compileShader(sh);
        gl.attachShader(prog, sh);
        shaders.push(sh);
      }
      ["position", "normal", "color"].forEach((n, k) => gl.bindAttribLocation(prog, k, n));
      gl.linkProgram(prog);
      if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) { // the one wait for the compiler, now
        const why = shaders.map((sh) => gl.getShaderInfoLog(sh)).join(" ").trim() || gl.getProgramInfoLog(prog);
        throw new Error("shader: " + why);
      }
      this.prog = prog;
      this.u = {};
      for (const n of ["viewProj", "eye", "keyDir", "fillDir", "keyColor", "fillColor", "ambient", "roughness"]) {
        this.u[n] = gl.getUniformLocation(prog, n);
      }
      gl.useProgram(prog);
      gl.enable(gl.DEPTH_TEST);
      gl.clearColor(1, 1, 1, 1);
      this.w = canvas.width; this.h = canvas.height;
    }

    setSize(w, h) {
      if (w !== this.w || h !== this.h) { this.canvas.width = w; this.canvas.height = h; this.w = w; this.h = h; }
      this.gl.viewport(0, 0, w, h);
    }

    /** GPU buffers of one LOD mesh (made on its first draw). */
    upload(lod) {
      const gl = this.gl, vao = gl.createVertexArray();
      gl.bindVertexArray(vao);
      [lod.positions, lod.normals, lod.colors].forEach((data, k) => {
        const b = gl.createBuffer();
        gl.bindBuffer(gl.ARRAY_BUFFER, b);
        gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
        gl.enableVertexAttribArray(k);
        gl.vertexAttribPointer(k, 3, gl.FLOAT, false, 0, 0);
      });
      const ib = gl.createBuffer();
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, ib);
      gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, lod.indices, gl.STATIC_DRAW);
      gl.bindVertexArray(null);
      return { vao, count: lod.indices.length, type: lod.indices instanceof Uint32Array ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT };
    }

    /** Draw one view into the canvas at w x h device pixels. */
    draw(view, w, h) {
      const gl = this.gl, lod = view.shown;
      this.setSize(w, h);
      if (!lod.gpu) lod.gpu = this.upload(lod);
      const o = view.opts, d = view.distance;
      const near = Math.max(d - 1.8 * view.radius, d * 1e-3), far = d + 1.8 * view.radius;
      gl.uniformMatrix4fv(this.u.viewProj, false, viewProj(view, w / h, near, far));
      gl.uniform3fv(this.u.eye, view.eye);
      gl.uniform3fv(this.u.keyDir, view.keyDir);
      gl.uniform3fv(this.u.fillDir, view.fillDir);
      gl.uniform3f(this.u.keyColor, o.key_light, o.key_light, o.key_light);
      gl.uniform3f(this.u.fillColor, o.fill_light, o.fill_light, o.fill_light);
      const amb = o.ambient * Math.PI; // three.js: ambient x albedo / pi (view.js' factor pi)
      gl.uniform3f(this.u.ambient, amb, amb, amb);
      gl.uniform1f(this.u.roughness, o.roughness);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      gl.bindVertexArray(lod.gpu.vao);
      gl.drawElements(gl.TRIANGLES, lod.gpu.count, lod.gpu.type, 0);
      gl.bindVertexArray(null);
    }
  }

  /** three.js' PerspectiveCamera projection x the camera's inverse pose (column-major). */
  function viewProj(view, aspect, near, far) {
    const t = 1 / Math.tan((view.opts.yfov * Math.PI / 180) / 2);
    const { right: r, up: u, back: b } = view.frame, e = view.eye;
    const P = [t / aspect, 0, 0, 0, 0, t, 0, 0, 0, 0, -(far + near) / (far - near), -1, 0, 0, -2 * far * near / (far - near), 0];
    const dot = (p, q) => p[0] * q[0] + p[1] * q[1] + p[2] * q[2];
    const Vw = [r[0], u[0], b[0], 0, r[1], u[1], b[1], 0, r[2], u[2], b[2], 0, -dot(r, e), -dot(u, e), -dot(b, e), 1];
    return new Float32Array(mul(P, Vw));
  }

  /** One model (every LOD of a glb), its camera and lights: view.js' ThumbView without three.js. */
  class ThumbGL {
    constructor(lods, opts) {
      this.opts = Object.assign({}, V.DEFAULTS, opts || {});
      this.lods = lods;
      const b = this.opts.bounds;
      this.bounds = b;
      this.center = [0, 1, 2].map((i) => (b[0][i] + b[1][i]) / 2);
      this.radius = 0.5 * Math.hypot(b[1][0] - b[0][0], b[1][1] - b[0][1], b[1][2] - b[0][2]) || 1;
      this.distances = new Map();
      this.shown = lods[this.opts.scene || 0] || lods[0];
      this.setView(this.opts.azimuth, this.opts.elevation);
    }

    lodNames() { return this.lods.map((l) => l.name); }

    setLod(name) {
      const lod = V.findLod(this.lods, name);
      this.shown = lod;
      return lod.name;
    }

    setView(azimuth, elevation) {
      this.distance = V.aim(this, azimuth, elevation);
      const f = V.basis(this.azimuth, this.elevation), c = this.center, d = this.distance;
      this.frame = f;
      this.eye = new Float32Array([0, 1, 2].map((i) => c[i] + f.back[i] * d));
      this.keyDir = new Float32Array(lightDir(f, -35, 35));
      this.fillDir = new Float32Array(lightDir(f, 50, 10));
    }
  }

  /* view.js' placeLight: the light shines along -(right sy cp + up sp + back cy cp) */
  function lightDir(f, yaw, pitch) {
    const D = Math.PI / 180, cy = Math.cos(yaw * D), sy = Math.sin(yaw * D), cp = Math.cos(pitch * D), sp = Math.sin(pitch * D);
    return [0, 1, 2].map((i) => f.right[i] * sy * cp + f.up[i] * sp + f.back[i] * cy * cp);
  }

  /** A ThumbGL of a glb's bytes (ArrayBuffer); opts: bounds, azimuth, elevation (view.js' ThumbView's). */
  function loadModel(buffer, opts) {
    const g = parseGlb(buffer);
    const lods = lodMeshes(g);
    if (!lods.length) throw new Error("glb without scenes");
    const ext = (g.json.extras || {}).gltf_thumbs || {};
    const o = { bounds: ext.bounds, scene: g.json.scene || 0 };
    for (const [k, v] of Object.entries(opts || {})) if (v !== undefined) o[k] = v;
    if (!o.bounds) throw new Error("glb without extras.gltf_thumbs.bounds (and none given)");
    return new ThumbGL(lods, o);
  }

  global.GTGL = { parseGlb, readAccessor, lodMeshes, Renderer, ThumbGL, loadModel };
})(typeof window !== "undefined" ? window : self);
