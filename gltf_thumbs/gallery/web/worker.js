/* gltf-thumbs worker.js: the gallery's 3D views, drawn off the main thread.
 *
 * Runs in a dedicated Worker made from a blob URL (file:// pages cannot start
 * a worker from a file, nor can the worker importScripts one): gallery/page.py
 * writes web/worker-src.js, which holds view.js + glview.js + this file as
 * one string (plain WebGL 2, the default), and web/worker-three-src.js with
 * vendor/three.bundle.js + view.js + this file (three.js, ?renderer=three);
 * gallery.js (mode "worker", the default where OffscreenCanvas exists)
 * starts the worker from one of them. Starting WebGL on SwiftShader blocks
 * the thread that does it for a second or more; here that is this worker, so
 * the page keeps painting posters and turning the 2D strips meanwhile.
 *
 * Drawing: one small WebGL OffscreenCanvas, opaque white background; each
 * cell's view is drawn there and handed to the cell's own canvas (which the
 * page gave us with transferControlToOffscreen) as an ImageBitmap
 * (transferToImageBitmap into a "bitmaprenderer" context: no copy, no 2D
 * canvas). Draws are batched per animation frame; only dirty cells draw.
 *
 * Messages in:  {type: "init", cells: [{id, canvas, w, h, bounds, az, el, lod}]}
 *               {type: "model", id, b64} {type: "view", id, az, el}
 *               {type: "lod", id, lod}   {type: "size", id, w, h}
 * Messages out: {type: "webgl", ok, error, backend, ms}, {type: "loaded", id, ms},
 *               {type: "failed", id, error}, {type: "drawn", id, az, el, ms}
 */
(function () {
  "use strict";
  let backend = null, queued = false;
  const views = new Map();
  const raf = self.requestAnimationFrame ? (f) => self.requestAnimationFrame(f) : (f) => setTimeout(f, 0);

  function queue() { if (!queued) { queued = true; raf(draw); } }

  /** {name, canvas, draw(thumb, w, h), load(ArrayBuffer, opts) -> Promise<thumb>} */
  function makeBackend(w, h) {
    const canvas = new OffscreenCanvas(w, h);
    if (self.GTGL) { // plain WebGL 2 (glview.js)
      const r = new self.GTGL.Renderer(canvas);
      r.setSize(w, h);
      return { name: "gl", canvas, draw: (t, w, h) => r.draw(t, w, h),
               load: async (buf, o) => self.GTGL.loadModel(buf, o) };
    }
    const r = GTView.makeRenderer(canvas, {}); // three.js (view.js)
    r.setClearColor(0xffffff, 1); // opaque: the bitmap replaces the cell's poster
    r.setPixelRatio(1);
    r.setSize(w, h, false); // the costly first setSize, now
    r.autoClear = false;
    let sw = w, sh = h;
    return {
      name: "three", canvas,
      draw(t, w, h) {
        if (w !== sw || h !== sh) { r.setSize(w, h, false); sw = w; sh = h; }
        t.camera.aspect = w / h;
        t.camera.updateProjectionMatrix();
        r.clear();
        r.render(t.scene, t.camera);
      },
      load: async (buf, o) => new GTView.ThumbView(await GTView.parseGlb(buf), o),
    };
  }

  function draw() {
    queued = false;
    if (!backend) return;
    for (const [id, v] of views) {
      if (!v.dirty || !v.thumb || v.w < 1 || v.h < 1) continue;
      v.dirty = false;
      const t = performance.now();
      backend.draw(v.thumb, v.w, v.h);
      if (!v.ctx) v.ctx = v.canvas.getContext("bitmaprenderer");
      v.ctx.transferFromImageBitmap(backend.canvas.transferToImageBitmap());
      self.postMessage({ type: "drawn", id, az: v.thumb.azimuth, el: v.thumb.elevation, ms: performance.now() - t });
    }
  }

  function bytes(b64) {
    if (typeof Uint8Array.fromBase64 === "function") return Uint8Array.fromBase64(b64).buffer;
    const s = atob(b64), out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out.buffer;
  }

  async function model(v, id, b64) {
    try {
      const t = performance.now();
      v.thumb = await backend.load(bytes(b64), { bounds: v.bounds, azimuth: v.az, elevation: v.el });
      v.thumb.setLod(v.lod);
      self.postMessage({ type: "loaded", id, ms: performance.now() - t }); // the page answers with the view
    } catch (err) {
      self.postMessage({ type: "failed", id, error: String(err && err.message || err) });
    }
  }

  self.onmessage = (e) => {
    const m = e.data;
    if (m.type === "init") {
      for (const c of m.cells) views.set(c.id, Object.assign({ thumb: null, ctx: null, dirty: false }, c));
      const first = m.cells[0] || { w: 1, h: 1 }, t = performance.now();
      try {
        backend = makeBackend(first.w || 1, first.h || 1);
        self.postMessage({ type: "webgl", ok: true, backend: backend.name, ms: performance.now() - t });
      } catch (err) {
        backend = null;
        self.postMessage({ type: "webgl", ok: false, error: String(err && err.message || err) });
      }
      return;
    }
    const v = views.get(m.id);
    if (!v) return;
    if (m.type === "model") {
      if (!backend) { self.postMessage({ type: "failed", id: m.id, error: "no WebGL" }); return; }
      model(v, m.id, m.b64);
    } else if (m.type === "view") {
      v.az = m.az; v.el = m.el;
      if (v.thumb) { v.thumb.setView(m.az, m.el); v.dirty = true; queue(); }
    } else if (m.type === "lod") {
      v.lod = m.lod;
      if (v.thumb) { v.thumb.setLod(m.lod); v.dirty = true; queue(); }
    } else if (m.type === "size") {
      v.w = m.w; v.h = m.h;
      if (v.thumb) { v.dirty = true; queue(); }
    }
  };
})();
