/* gltf-thumbs gallery.js: a grid of turnable thumbnails on one WebGL context.
 *
 * A classic script after vendor/three.bundle.js and view.js; reads the
 * manifest that gallery/page.py embeds (<script type="application/json"
 * id="gt-manifest">) and sets window.GTGallery (its state is what the tests
 * and bench/bench_gallery.py read).
 *
 * Decisions:
 * - One WebGLRenderer for the whole page: browsers cap live WebGL contexts
 *   (~16 in Chromium), so a context per thumbnail cannot show 100. Two ways
 *   were built and measured (bench/bench_gallery.py, ?mode=):
 *   "scissor" (three.js' "multiple elements" pattern): one canvas fixed
 *   behind the page, each cell drawn into its rectangle with setViewport/
 *   setScissor; the drawing buffer is the size of the window (2000 x 2700 px
 *   for 100 cells on screen), preserved, and redrawn on every scroll.
 *   "blit" (default): a small offscreen WebGL canvas the size of one cell;
 *   each cell is drawn there and copied (drawImage) into the cell's own 2D
 *   canvas, which then scrolls with the page like an image. Only dirty cells
 *   are drawn in either (a drag redraws one cell). See bench_gallery's table
 *   for the times and memory of both; "blit" was kept (docs/decisions/gallery.md).
 * - "worker" (default where OffscreenCanvas and Worker exist): the "blit"
 *   drawing, moved into a dedicated Worker (web/worker.js; started from a
 *   blob URL of web/worker-src.js, a string of view.js + glview.js +
 *   worker.js, because a file:// page cannot start a worker from a file,
 *   nor can that worker importScripts one: tried, NetworkError).
 *   Each cell's 3D canvas is handed to the worker (transferControlToOffscreen)
 *   and sits on top of the poster and the 2D strip, empty until its first
 *   frame. Starting WebGL on SwiftShader blocks its thread for a second or
 *   more; in the worker that thread is not the page's, which meanwhile shows
 *   the posters and turns the 2D strips. The models' scripts load once the
 *   strips are decoded and their base64 is posted to the worker, which
 *   parses it. In this mode the page itself does not load three.js;
 *   ?mode=blit and ?mode=scissor load it on the page.
 *   The worker draws with plain WebGL 2 (web/glview.js: our glb layout and
 *   three.js' MeshStandardMaterial look, checked pixel by pixel against
 *   three.js by tests/test_gallery.py) instead of three.js (?renderer=three:
 *   web/worker-three-src.js, 650 KB): see docs/decisions/gallery.md for the
 *   bench. What a trace of the page showed (bench/profile_gallery.py, 100
 *   models in a 1984 x 2900 window): the page's main thread is mostly idle
 *   once the cells are built; the bottleneck is the GPU process, which on
 *   SwiftShader spends 150-250 ms compositing each frame of so large a
 *   window (SkiaOutputSurfaceImplOnGpu::SwapBuffers; 50 ms for an empty page,
 *   +~90 ms for the 100 cell canvases) and up to 1 s while images upload and
 *   WebGL starts, and input events wait for frames. So: fewer round trips to
 *   it (glview's one small program, no parameter queries), and the canvases
 *   made after reading every cell's size once (reading sizes between canvas
 *   insertions forced a layout per cell: 250 ms). Tried and not kept: the
 *   worker reading its pixels back (readPixels) for software canvases on the
 *   page (idle frames 133-183 ms instead of 233 ms, but each readPixels
 *   waits for the busy GPU process, 190 ms a cell: 3D after 23 s; with one
 *   readPixels per 24 cells the GPU process used twice the CPU, 3.1-3.4 s
 *   against 1.3-1.9 s); starting the worker after the strips (?late: drag
 *   on screen 7% sooner in one run, 3D 28% later); GPU 2D canvases for the
 *   2D strip (?c2d=gpu: no faster, more CPU and memory); a separate 128 px
 *   poster WebP per model with the strip decoded off screen (less image
 *   upload; with WebGL on screen 3.6 vs 4.6 s in one run, without WebGL
 *   4.4 vs 3.4 s: noise, one more decode per model); 10 models per data
 *   script instead of one (the page's main thread no less busy in traces).
 * - Geometry arrives as one classic script per model (models/ID.js calling
 *   GTGallery.data(id, base64)): from file:// Chromium blocks fetch/XHR and
 *   ES modules, but not <script src>. Loaded a few at a time, in page order
 *   (cells the user touched first).
 * - The 2D poster (an <img>) covers the cell until its first 3D frame has
 *   been drawn, and stays when WebGL is missing or a model fails to load.
 * - Turnable before WebGL is up: each model has a 2D turntable strip (the
 *   renderer's frames of its default LOD side by side, one WebP that
 *   gallery/page.py writes; manifest "sprite"). A drag before the model's 3D view
 *   is ready (or without WebGL) turns through those frames, on the cell's 2D
 *   canvas: frame k shows azimuth sprite.azimuth + 360 k / frames, the
 *   nearest one to the cell's azimuth, the 3D view's convention. 2D turns
 *   azimuth only (the frames have one elevation). When the 3D view takes
 *   over it starts at the azimuth of the frame on screen, so it does not jump.
 *   The strip shows the default LOD whatever LOD is picked; the pick applies
 *   when the 3D view is there, and until then the cell says so in a line over
 *   its image ("lod7: loading 3D…", or without WebGL "3D off: the image
 *   shows lod50"). A drag or a LOD pick on a cell without its 3D view moves
 *   that model to the front of the loading queue (hurry).
 * - One image per model: the poster shown is the strip's frame at the poster's
 *   azimuth (the strip <img> in a cropping wrapper), and that same decoded
 *   image is the 2D turntable. Measured (bench_gallery, 100 models, same run,
 *   load 2.3 -> 3.0): posters 1.35 s vs 1.76 s with a separate poster image,
 *   all turnable 1.35 vs 1.92 s, drag answered 2.31 vs 2.55 s, 3D 3.1 vs 2.9 s
 *   (noise), PSS about the same; a second run (load 1.3 -> 3.1): posters
 *   2.12 vs 1.28 s, turnable 2.12 vs 2.27 s, answered 2.64 vs 2.65 s, 3D 3.03
 *   vs 3.45 s, so the poster gain is noise, turnable/answered are no worse.
 *   Moving the strip <img> for 2D turns instead of drawing on a canvas was
 *   measured too (answered 2.64 vs 2.52 s with the canvas) and not kept.
 *   ?posterimg keeps the separate poster (the
 *   manifest's "poster", also used when a model has no strip). Starting the
 *   worker only after the posters were decoded was slower (answered 2.58 s,
 *   3D 3.43 s), so the worker still starts at once.
 * - Every name and path from the library goes into the page through
 *   textContent or attributes (never innerHTML), so markup in a file name
 *   shows as text.
 * - Turning: pointer events (mouse, pen and touch alike); horizontal drag
 *   turns around +Y, vertical drag (mouse) tilts; touch-action pan-y keeps
 *   vertical swipes scrolling the page on touch screens.
 */
(function (global) {
  "use strict";
  const t0 = 0; // times are ms since navigation start (performance.now())
  const manifest = JSON.parse(document.getElementById("gt-manifest").textContent);
  const state = {
    models: manifest.models.length, loaded: 0, drawn: 0, failed: 0, errors: [],
    webgl: false, readyMs: null, firstDrawMs: null, draws: 0, scriptMs: performance.now(),
    postersMs: null, drawMs: [],
    strips: 0, stripsMs: null, turnable: 0, turnableMs: null, frames2d: 0,
  };
  const cells = [];
  const byId = new Map();
  const POSTER_STRIP = !new URLSearchParams(location.search).has("posterimg"); // see the header
  const C2D_GPU = new URLSearchParams(location.search).get("c2d") === "gpu"; // see context2d
  let renderer = null, canvas = null, allDirty = true, frameQueued = false, sizeW = 0, sizeH = 0;
  let webglOff = false;
  let mode = "blit";
  let worker = null; // mode "worker": the 3D views live in a Worker (worker.js)
  let readyResolve;
  const ready = new Promise((r) => { readyResolve = r; });

  // performance marks: bench/profile_gallery.py lists them on its trace
  function mark(name) { try { performance.mark(name); } catch (_) { /* no User Timing */ } }

  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function kb(n) { return n >= 1048576 ? (n / 1048576).toFixed(1) + " MB" : (n / 1024).toFixed(1) + " KB"; }

  function lodButtons(container, names, labels, onPick) {
    const buttons = names.map((name, i) => {
      const b = el("button", "gt-lod", labels[i]);
      b.type = "button";
      b.dataset.lod = name;
      b.addEventListener("click", () => onPick(name));
      container.appendChild(b);
      return b;
    });
    return (current) => buttons.forEach((b) => b.classList.toggle("gt-on", b.dataset.lod === current));
  }

  function buildCell(m, index) {
    const cell = el("figure", "gt-cell");
    cell.dataset.id = m.id;
    cell.dataset.index = String(index);
    const view = el("div", "gt-view");
    view.title = "drag to turn";
    let poster = null;
    if (m.sprite && POSTER_STRIP) {
      // the poster is the strip's frame at the poster's azimuth: one image per model
      // (decoded once, then also the 2D turntable), cropped by a wrapper
      const wrap = el("div", "gt-pwrap");
      poster = el("img", "gt-poster gt-pstrip");
      poster.alt = m.name;
      poster.decoding = "async";
      poster.src = m.sprite.src;
      const sp = m.sprite, k = ((Math.round((m.azimuth - sp.azimuth) * sp.frames / 360) % sp.frames) + sp.frames) % sp.frames;
      poster.style.width = (100 * sp.frames) + "%";
      poster.style.left = (-100 * k) + "%";
      wrap.appendChild(poster);
      view.appendChild(wrap);
    } else if (m.poster) {
      poster = el("img", "gt-poster");
      poster.alt = m.name;
      poster.decoding = "async";
      poster.src = m.poster;
      view.appendChild(poster);
    } else {
      view.appendChild(el("div", "gt-noposter", "no poster"));
    }
    cell.appendChild(view);
    const cap = el("figcaption", "gt-meta");
    // --compact: the details box shows on hover or focus; a focusable caption lets a tap
    // (touch screens have no hover) or Tab open it
    if (document.body.classList.contains("gt-compact")) cap.tabIndex = 0;
    const name = el("div", "gt-name", m.name);
    name.title = m.name;
    cap.appendChild(name);
    const more = el("div", "gt-more"); // LODs, info, links (with --compact: shown on hover)
    const lodBar = el("div", "gt-lods");
    const c = { m, index, cell, view, poster, thumb: null, lod: m.default_lod, az: m.azimuth, el: m.elevation,
                dirty: false, drawn: false, info: null, mark: null, strip: null, frame: null, turnable: false,
                canvas: null, ctx: null, paints: 0, shownAz: m.azimuth, shownMs: null, log: [] };
    c.mark = lodButtons(lodBar, m.lods.map((l) => l.name), m.lods.map((l) => String(l.budget ?? l.name)),
                        (name) => setLod(c, name));
    more.appendChild(lodBar);
    c.info = el("div", "gt-info");
    more.appendChild(c.info);
    const links = el("div", "gt-links");
    const glb = el("a", null, "glb");
    glb.href = m.glb;
    links.appendChild(glb);
    if (m.source_href) {
      const src = el("a", null, "source");
      src.href = m.source_href;
      src.title = m.source_name;
      links.appendChild(src);
    } else if (m.source_name) {
      links.appendChild(el("span", "gt-src", "source: " + m.source_name));
    }
    more.appendChild(links);
    cap.appendChild(more);
    cell.appendChild(cap);
    c.mark(c.lod);
    describe(c);
    attachDrag(c);
    return c;
  }

  function describe(c) {
    const lod = c.m.lods.find((l) => l.name === c.lod) || c.m.lods[0];
    const bits = [c.m.parts + " parts", kb(c.m.bytes)];
    if (lod) bits.push(lod.name + ": " + (lod.cylinders ?? "?") + " d-cyl, " + lod.triangles + " tri");
    c.info.textContent = bits.join(" · ");
  }

  function setLod(c, name, all) {
    if (!c.m.lods.some((l) => l.name === name)) return;
    c.lod = name;
    c.mark(name);
    describe(c);
    if (c.thumb) { c.thumb.setLod(name); markDirty(c); }
    if (worker) worker.postMessage({ type: "lod", id: c.m.id, lod: name });
    if (!c.drawn) { // the 2D strip and poster show one LOD only: say so, and hurry the 3D view
      const strip = (c.m.sprite && c.m.sprite.lod) || c.m.default_lod;
      note(c, name === strip ? "" : webglOff ? "3D off: the image shows " + strip : name + ": loading 3D…");
      if (!all) hurry(c);
    }
  }

  /** A line over the cell's image (a LOD picked before its 3D view is there); "" clears it. */
  function note(c, text) {
    if (text) c.view.dataset.note = text; else delete c.view.dataset.note;
  }

  function attachDrag(c) {
    let last = null;
    c.view.addEventListener("pointerdown", (e) => {
      if (e.button !== 0) return;
      last = [e.clientX, e.clientY];
      hurry(c); // turned before its 3D view is there: load this model next
      c.view.setPointerCapture(e.pointerId);
      c.view.classList.add("gt-dragging");
      e.preventDefault();
    });
    c.view.addEventListener("pointermove", (e) => {
      if (!last) return;
      const dx = e.clientX - last[0], dy = e.clientY - last[1];
      last = [e.clientX, e.clientY];
      c.az -= dx * 0.6;
      if (c.thumb || c.remote) {
        if (e.pointerType !== "touch") c.el = Math.max(-80, Math.min(80, c.el + dy * 0.4));
        setView(c);
      } else {
        showFrame(c); // 2D: the strip's nearest frame (no tilt: one elevation)
      }
    });
    const end = (e) => { last = null; c.view.classList.remove("gt-dragging"); try { c.view.releasePointerCapture(e.pointerId); } catch (_) { /* not captured */ } };
    c.view.addEventListener("pointerup", end);
    c.view.addEventListener("pointercancel", end);
  }

  // ---- the 2D turntable strip (see the header) ----
  function stripFrame(c, az) {
    const sp = c.m.sprite, step = 360 / sp.frames;
    return ((Math.round((az - sp.azimuth) / step) % sp.frames) + sp.frames) % sp.frames;
  }
  function frameAzimuth(c, k) { const sp = c.m.sprite; return (sp.azimuth + 360 * k / sp.frames) % 360; }

  // the cells' 2D canvases (2D strip turns) are software canvases, painted with the page
  // instead of being GPU layers of their own (?c2d=gpu: the browser's default)
  function context2d(cv) { return cv.getContext("2d", C2D_GPU ? {} : { willReadFrequently: true }); }

  function cellCanvas(c) {
    if (!c.canvas) {
      c.canvas = el("canvas", "gt-c2d");
      c.view.insertBefore(c.canvas, c.view.firstChild);
    }
    return c.canvas;
  }

  function showFrame(c) {
    if (!c.strip || c.drawn) return;
    const k = stripFrame(c, c.az);
    if (k === c.frame) return;
    const cv = cellCanvas(c), r = c.view.getBoundingClientRect();
    const dpr = Math.min(window.devicePixelRatio || 1, 2);
    const px = Math.max(1, Math.round(r.width * dpr)), py = Math.max(1, Math.round(r.height * dpr));
    if (cv.width !== px || cv.height !== py) { cv.width = px; cv.height = py; }
    if (!c.ctx) c.ctx = context2d(cv);
    const s = c.m.sprite.size, side = Math.min(px, py);
    c.ctx.imageSmoothingQuality = "high";
    c.ctx.fillStyle = "#fff";
    c.ctx.fillRect(0, 0, px, py);
    c.ctx.drawImage(c.strip, k * s, 0, s, s, (px - side) / 2, (py - side) / 2, side, side);
    c.frame = k;
    c.cell.classList.add("gt-2d");
    state.frames2d++;
    painted(c, frameAzimuth(c, k), "2d");
  }

  function loadStrips() {
    const todo = cells.filter((c) => c.m.sprite);
    if (!todo.length) { state.stripsMs = performance.now() - t0; stripsDone(); return; }
    let left = todo.length;
    for (const c of todo) {
      let img = c.poster && c.poster.classList.contains("gt-pstrip") ? c.poster : null;
      if (!img) { img = new Image(); img.decoding = "async"; img.src = c.m.sprite.src; }
      img.decode().then(() => {
        c.strip = img;
        state.strips++;
        turnable(c);
      }, () => { state.errors.push(c.m.name + ": cannot load its turntable strip"); }).finally(() => {
        if (--left === 0) { state.stripsMs = performance.now() - t0; mark("gt-strips"); stripsDone(); }
      });
    }
  }

  function painted(c, az, kind) {
    c.paints++; c.shownAz = az; c.shownMs = performance.now() - t0;
    if (c.log.length >= 64) return;
    // what the bench reads: [ms painted, azimuth, "2d"|"3d", ms on screen]; "on screen" = the
    // second animation frame after the paint: rAF waits while the previous frame is still being
    // drawn, so by then the frame holding this paint has been handed to the display
    const entry = [c.shownMs, az, kind, null];
    c.log.push(entry);
    requestAnimationFrame(() => requestAnimationFrame(() => { entry[3] = performance.now() - t0; }));
  }

  function turnable(c) {
    if (c.turnable) return;
    c.turnable = true;
    c.cell.classList.add("gt-turnable");
    if (++state.turnable === cells.length) { state.turnableMs = performance.now() - t0; mark("gt-turnable"); }
  }

  function markDirty(c) { c.dirty = true; queue(); }
  function setView(c) {
    if (c.thumb) { c.thumb.setView(c.az, c.el); markDirty(c); }
    else if (c.remote) worker.postMessage({ type: "view", id: c.m.id, az: c.az, el: c.el });
  }
  function queue() { if (!frameQueued) { frameQueued = true; requestAnimationFrame(draw); } }

  function draw() {
    frameQueued = false;
    if (!renderer) return;
    const start = performance.now();
    const newly = mode === "blit" ? drawBlit() : drawScissor();
    allDirty = false;
    state.drawMs.push(performance.now() - start);
    if (state.drawMs.length > 500) state.drawMs.shift();
    if (newly) {
      state.drawn += newly;
      if (state.firstDrawMs === null) state.firstDrawMs = performance.now() - t0;
    }
    checkReady(); // also when the last models to load are off screen (drawn when scrolled to)
  }

  function visibleRect(c, w, h) {
    const r = c.view.getBoundingClientRect();
    return (r.bottom < 0 || r.top > h || r.right < 0 || r.left > w || r.width < 2) ? null : r;
  }

  function shown(c) {
    state.draws++;
    if (c.drawn) return 0;
    c.drawn = true;
    c.cell.classList.add("gt-3d");
    note(c, "");
    turnable(c);
    if (mode === "scissor" && c.canvas) c.canvas.style.visibility = "hidden"; // the 3D shows behind
    return 1;
  }

  /* mode "scissor": one canvas fixed behind the page, a viewport per cell */
  function drawScissor() {
    const w = window.innerWidth, h = window.innerHeight;
    if (w !== sizeW || h !== sizeH) { renderer.setSize(w, h, false); sizeW = w; sizeH = h; allDirty = true; }
    const full = allDirty;
    if (full) { renderer.setScissorTest(false); renderer.clear(); }
    renderer.setScissorTest(true);
    let newly = 0;
    for (const c of cells) {
      if (!c.thumb || !(full || c.dirty)) continue;
      c.dirty = false;
      const r = visibleRect(c, w, h);
      if (!r) continue;
      const x = Math.round(r.left), y = Math.round(h - r.bottom), s = Math.round(r.width), t = Math.round(r.height);
      renderer.setViewport(x, y, s, t);
      renderer.setScissor(x, y, s, t);
      c.thumb.camera.aspect = s / t;
      c.thumb.camera.updateProjectionMatrix();
      if (!full) renderer.clear(); // a full redraw cleared the whole canvas once
      renderer.render(c.thumb.scene, c.thumb.camera);
      painted(c, c.thumb.azimuth, "3d");
      newly += shown(c);
    }
    return newly;
  }

  /* mode "blit": one small offscreen WebGL canvas; each cell's image is copied
   * into the cell's own 2D canvas, which scrolls with the page (no redraw on scroll) */
  function drawBlit() {
    const w = window.innerWidth, h = window.innerHeight, dpr = Math.min(window.devicePixelRatio || 1, 2);
    let newly = 0;
    // read every rectangle first, then draw: interleaving reads with canvas resizes
    // forced a layout per cell (185 ms of 100 cells in a profile)
    const todo = [];
    for (const c of cells) {
      if (!c.thumb || !(allDirty || c.dirty)) continue;
      const r = visibleRect(c, w, h);
      if (r) todo.push([c, r]); // an off-screen cell stays dirty: drawn when scrolled into view
    }
    for (const [c, r] of todo) {
      c.dirty = false;
      const px = Math.max(1, Math.round(r.width * dpr)), py = Math.max(1, Math.round(r.height * dpr));
      if (px !== sizeW || py !== sizeH) { renderer.setSize(px, py, false); sizeW = px; sizeH = py; }
      c.thumb.camera.aspect = px / py;
      c.thumb.camera.updateProjectionMatrix();
      renderer.clear();
      renderer.render(c.thumb.scene, c.thumb.camera);
      if (!c.ctx) c.ctx = cellCanvas(c).getContext("2d");
      if (c.canvas.width !== px || c.canvas.height !== py) { c.canvas.width = px; c.canvas.height = py; }
      c.ctx.clearRect(0, 0, px, py);
      c.ctx.drawImage(renderer.domElement, 0, 0);
      painted(c, c.thumb.azimuth, "3d");
      newly += shown(c);
    }
    return newly;
  }

  function checkReady() {
    if (state.readyMs === null && state.loaded + state.failed === state.models &&
        cells.every((c) => c.drawn || !(c.thumb || c.remote) || offscreen(c))) {
      state.readyMs = performance.now() - t0;
      mark("gt-ready");
      document.documentElement.dataset.gtReady = "1";
      readyResolve(state);
    }
  }

  function offscreen(c) {
    const r = c.view.getBoundingClientRect();
    return r.bottom < 0 || r.top > window.innerHeight || r.right < 0 || r.left > window.innerWidth;
  }

  // ---- loading: one data script per model, a few at a time ----
  // in page order, except cells the user turned or re-LODed first (hurry)
  let next = 0, inFlight = 0, pumping = false;
  const PARALLEL = 8, urgent = [];
  function nextCell() {
    while (urgent.length) { const c = urgent.shift(); if (!c.requested) return c; }
    while (next < cells.length) { const c = cells[next++]; if (!c.requested) return c; }
    return null;
  }
  function hurry(c) {
    if (c.requested || c.drawn || webglOff) return;
    urgent.push(c);
    if (pumping) pump(); // else the first when loading starts (after the strips, or go3d())
  }
  function pump() {
    pumping = true;
    while (inFlight < PARALLEL) {
      const c = nextCell();
      if (!c) break;
      c.requested = true;
      inFlight++;
      const s = document.createElement("script");
      s.src = c.m.data;
      s.onerror = () => { fail(c, "cannot load " + c.m.data); inFlight--; pump(); };
      s.onload = () => { s.remove(); inFlight--; pump(); }; // data() ran, its parse is queued
      document.head.appendChild(s);
    }
  }

  function fail(c, why) {
    state.failed++;
    state.errors.push(c.m.name + ": " + why);
    c.cell.classList.add("gt-failed");
    checkReady();
  }

  async function data(id, b64) {
    const c = byId.get(id);
    if (!c) return;
    if (worker) { worker.postMessage({ type: "model", id, b64 }); return; }
    try {
      if (!renderer) throw new Error("no WebGL");
      const gltf = await GTView.parseGlb(GTView.base64ToBuffer(b64));
      if (c.frame !== null) c.az = frameAzimuth(c, c.frame); // start where the 2D strip is
      c.thumb = new GTView.ThumbView(gltf, { bounds: c.m.bounds, azimuth: c.az, elevation: c.el });
      c.thumb.setLod(c.lod);
      state.loaded++;
      markDirty(c);
    } catch (err) {
      fail(c, String(err && err.message || err));
    }
  }

  function setAll(name) {
    for (const c of cells) {
      const budgets = c.m.lods.map((l) => l.name);
      let pick = name;
      if (name === "finest") pick = budgets[0];
      else if (name === "coarsest") pick = budgets[budgets.length - 1];
      if (budgets.includes(pick)) setLod(c, pick, true);
    }
    markAll(name);
  }
  let markAll = () => {};
  let held = null;
  let stripsDone;
  const strips = new Promise((r) => { stripsDone = r; });

  function start() {
    const title = el("h1", null, manifest.title);
    const bar = document.getElementById("gt-bar");
    bar.appendChild(title);
    const summary = el("span", "gt-summary", manifest.models.length + " models");
    bar.appendChild(summary);
    const all = el("span", "gt-all", "all: ");
    const names = ["coarsest", ...manifest.all_lods, "finest"];
    markAll = lodButtons(all, names, names.map((n) => n.replace(/^lod/, "")), setAll);
    bar.appendChild(all);
    const status = el("span", "gt-status");
    bar.appendChild(status);
    const grid = document.getElementById("gt-grid");
    manifest.models.forEach((m, i) => {
      const c = buildCell(m, i);
      cells.push(c);
      byId.set(m.id, c);
      grid.appendChild(c.cell);
    });
    canvas = document.getElementById("gt-canvas");
    const q = new URLSearchParams(location.search);
    const off = q.has("nowebgl");
    const want = q.get("mode");
    mode = want === "scissor" || want === "blit" ? want : workerSupported() ? "worker" : "blit";
    state.mode = off ? null : mode;
    const posters = cells.filter((c) => c.poster).map((c) => c.poster.decode().catch(() => null));
    Promise.all(posters).then(() => { state.postersMs = performance.now() - t0; });
    loadStrips();
    if (off) noWebgl(status, "turned off (?nowebgl)");
    // the worker starts at once: starting it after the strips were decoded kept the page
    // busy (its 650 KB script, the canvases, the models) just when it became turnable (bench)
    else if (mode === "worker" && q.has("late")) strips.then(() => requestAnimationFrame(() => requestAnimationFrame(() => startWorker(status, q.has("hold3d")))));
    else if (mode === "worker") startWorker(status, q.has("hold3d"));
    else loadScripts(["three.bundle.js", "view.js"], () => startMain(status, q), (e) => noWebgl(status, e));
  }

  function noWebgl(status, why) {
    renderer = null;
    webglOff = true;
    document.body.classList.add("gt-no-webgl");
    status.textContent = "3D off (" + why + "): showing posters";
    if (state.readyMs === null) {
      state.readyMs = performance.now() - t0;
      document.documentElement.dataset.gtReady = "1";
      readyResolve(state);
    }
  }

  function loadScripts(names, done, failed) {
    if (!names.length) { done(); return; }
    const s = document.createElement("script");
    s.src = manifest.assets + "/" + names[0];
    s.onload = () => loadScripts(names.slice(1), done, failed);
    s.onerror = () => failed("cannot load " + names[0]);
    document.head.appendChild(s);
  }

  function workerSupported() {
    return typeof Worker === "function" && typeof OffscreenCanvas === "function" &&
      "transferControlToOffscreen" in HTMLCanvasElement.prototype && typeof Blob === "function";
  }

  function cellPixels(c) {
    const r = c.view.getBoundingClientRect(), dpr = Math.min(window.devicePixelRatio || 1, 2);
    return [Math.max(1, Math.round(r.width * dpr)), Math.max(1, Math.round(r.height * dpr))];
  }

  /* mode "worker" (default): worker.js draws every 3D view off the main thread, so
   * WebGL starting up (seconds on SwiftShader) does not stop posters and 2D strips */
  function startWorker(status, hold) {
    document.getElementById("gt-canvas").remove();
    const three = new URLSearchParams(location.search).get("renderer") === "three";
    loadScripts([three ? "worker-three-src.js" : "worker-src.js"], () => {
      mark("gt-worker-script");
      try {
        const url = URL.createObjectURL(new Blob([global.GTWorkerSource], { type: "text/javascript" }));
        worker = new Worker(url);
      } catch (err) {
        noWebgl(status, "no worker: " + (err && err.message || err));
        return;
      }
      worker.onerror = (e) => { e.preventDefault(); noWebgl(status, "worker: " + (e.message || "error")); };
      worker.onmessage = (e) => fromWorker(e.data, status);
      const list = [], transfer = [];
      // every cell's size first, then the canvases: reading a size after inserting a canvas
      // forced a layout per cell (250 ms for 100 cells in a trace, bench/profile_gallery.py)
      const sizes = cells.map(cellPixels);
      cells.forEach((c, i) => {
        const [w, h] = sizes[i];
        c.canvas3d = el("canvas", "gt-c3d");
        c.view.appendChild(c.canvas3d); // on top; transparent until the worker's first frame
        const oc = c.canvas3d.transferControlToOffscreen();
        transfer.push(oc);
        list.push({ id: c.m.id, canvas: oc, w, h, bounds: c.m.bounds, az: c.az, el: c.el, lod: c.lod });
      });
      worker.postMessage({ type: "init", cells: list }, transfer);
      mark("gt-worker-init");
      window.addEventListener("resize", () => {
        for (const c of cells) { const [w, h] = cellPixels(c); worker.postMessage({ type: "size", id: c.m.id, w, h }); }
      });
      // the models' scripts after the strips: until then the main thread decodes images
      // and answers drags (the worker is still starting WebGL, seconds on SwiftShader)
      if (hold) held = pump; else strips.then(pump);
    }, (why) => noWebgl(status, why));
  }

  function fromWorker(m, status) {
    if (m.type === "webgl") {
      mark("gt-webgl");
      if (m.ok) { state.webgl = true; state.backend = m.backend; state.webglStartMs = m.ms; }
      else { worker.terminate(); worker = null; noWebgl(status, m.error); }
      return;
    }
    const c = byId.get(m.id);
    if (!c) return;
    if (m.type === "loaded") {
      c.remote = true;
      state.loaded++;
      if (c.frame !== null) c.az = frameAzimuth(c, c.frame); // start where the 2D strip is
      setView(c);
    } else if (m.type === "failed") {
      fail(c, m.error);
    } else if (m.type === "drawn") {
      painted(c, m.az, "3d");
      state.drawMs.push(m.ms);
      if (state.drawMs.length > 500) state.drawMs.shift();
      state.drawn += shown(c);
      if (state.firstDrawMs === null) { state.firstDrawMs = performance.now() - t0; mark("gt-first-3d"); }
      checkReady();
    }
  }

  function startMain(status, q) {
    try {
      if (mode === "scissor") {
        renderer = GTView.makeRenderer(canvas, { preserveDrawingBuffer: true });
        renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
        // size the drawing buffer now, while the model scripts load: on SwiftShader,
        // allocating a 2000 x 2700 px buffer was the largest single cost (profile)
        sizeW = window.innerWidth; sizeH = window.innerHeight;
        renderer.setSize(sizeW, sizeH, false);
      } else {
        canvas.remove();
        for (const c of cells) cellCanvas(c); // the cells' 2D canvases, sized when first drawn
        renderer = GTView.makeRenderer(document.createElement("canvas"), {});
        renderer.setPixelRatio(1); // drawBlit sizes it in device pixels
      }
      renderer.autoClear = false;
      state.webgl = true;
    } catch (err) {
      noWebgl(status, err && err.message || "no WebGL");
      return;
    }
    const redrawAll = () => { allDirty = true; queue(); };
    // blit: cells scroll with the page; only cells still waiting for their first frame draw
    window.addEventListener("scroll", mode === "blit" ? queue : redrawAll, { passive: true });
    window.addEventListener("resize", redrawAll);
    // ?hold3d: the models' 3D views wait for GTGallery.go3d() (tests turn the 2D strip first)
    if (q.has("hold3d")) held = pump; else pump();
  }

  /** Redraw every visible cell now and wait for the GPU: ms (for bench/bench_gallery.py). */
  function timeFullRedraw() {
    if (!renderer) return null;
    const t = performance.now();
    allDirty = true;
    draw();
    renderer.getContext().finish();
    return performance.now() - t;
  }

  function info() {
    if (!renderer) return null;
    const i = renderer.info;
    return { geometries: i.memory.geometries, textures: i.memory.textures, programs: (i.programs || []).length,
             calls: i.render.calls, triangles: i.render.triangles };
  }

  function cellState(c) {
    return { id: c.m.id, lod: c.lod, az: c.az, el: c.el, drawn: c.drawn, frame: c.frame, turnable: c.turnable,
             shown: c.drawn ? "3d" : c.frame !== null ? "2d" : "poster", paints: c.paints, shownAz: c.shownAz,
             shownMs: c.shownMs, log: c.log };
  }

  global.GTGallery = { state, ready, data, setAll, timeFullRedraw, info, cell: (i) => cellState(cells[i]),
                       go3d: () => { if (held) { const f = held; held = null; f(); } }, setLod: (i, n) => setLod(cells[i], n),
                       turn: (i, az, el) => { const c = cells[i]; c.az = az; c.el = el; if (c.thumb || c.remote) setView(c); else showFrame(c); },
                       cells: () => cells.map(cellState) };
  start();
})(window);
