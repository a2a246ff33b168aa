// rendspace mix — the page. The state is a look (every light named); the server resolves it with
// the library's own code. Two mixing paths: the server's numba kernel (display-encoded RGBA8
// frames) or WebGL2 on half-float textures of the same pyramid level; chosen by measurement.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const S = {
    space: null, lights: [], solo: new Set(), exposure: 0, display: "srgb", view: "mix",
    allowNegative: false, pathWanted: new URLSearchParams(location.search).get("path") || "auto",
    path: "server", day: null, version: 0, shown: -1, requested: -1, inflight: 0, waiters: [], busy: false,
    vp: { z: 1, cx: 0, cy: 0, fitted: true }, last: null, message: "",
    timing: { server: null, gpu: null },
    measured: { server: null, gpu: null },
  };

  // --- weights: the look-file grammar -------------------------------------------------------
  function lightFromWeight(name, kind, w) {
    const L = { name, kind, on: true, gain: 1, mode: "none", kelvin: 5600, rgb: [1, 1, 1], fixed: null };
    setWeight(L, w);
    return L;
  }
  function setWeight(L, w) {
    L.on = true; L.mode = "none"; L.fixed = null;
    if (typeof w === "number") {
      if (w === 0) { L.on = false; L.gain = 1; } else { L.gain = w; }
    } else if (Array.isArray(w)) {
      L.mode = "rgb"; L.rgb = w.slice(); L.gain = 1;
    } else if (w && typeof w === "object") {
      const g = (w.intensity === undefined ? 1 : w.intensity) * (w.ev === undefined ? 1 : Math.pow(2, w.ev));
      const keys = Object.keys(w).filter((k) => k !== "intensity" && k !== "ev");
      L.gain = g;
      if (keys.length === 1 && keys[0] === "kelvin") { L.mode = "kelvin"; L.kelvin = w.kelvin; }
      else if (keys.length === 0) { L.mode = "none"; }
      else { L.mode = "fixed"; L.fixed = Object.fromEntries(keys.map((k) => [k, w[k]])); }
    } else {
      throw new Error(`weight of ${L.name} is not a look-file weight`);
    }
    if (weightNegative(L)) S.allowNegative = true;
  }
  function weightNegative(L) {
    return L.gain < 0 || (L.mode === "rgb" && L.rgb.some((v) => v < 0));
  }
  function weightOf(L) {
    if (!L.on || (S.solo.size && !S.solo.has(L.name))) return 0;
    const g = L.gain;
    if (L.mode === "kelvin") return { kelvin: L.kelvin, intensity: g };
    if (L.mode === "rgb") return L.rgb.map((v) => v * g);
    if (L.mode === "fixed") return Object.assign({}, L.fixed, { intensity: g });
    return g;
  }
  function lookObject() {
    const weights = {};
    for (const L of S.lights) weights[L.name] = weightOf(L);
    const look = { weights, exposure: S.exposure };
    if (S.day) {
      const d = S.day, on = d.on && !(S.solo.size && !S.solo.has("daylight"));
      const g = Math.pow(2, d.ev);
      for (const n of d.names) weights[n] = on ? (d.ev === 0 ? d.weights[n] : d.weights[n] * g) : 0;
      look.mixer = { daylight: dayParams(), daylight_on: d.on, daylight_ev: d.ev, source: d.source };
    }
    if (S.extra) Object.assign(look, S.extra);
    return look;
  }

  // --- server requests -----------------------------------------------------------------------
  async function api(path, body, binary) {
    const opt = body === undefined ? {} : { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) };
    const r = await fetch(path, opt);
    if (!r.ok) {
      let msg = `${r.status}`;
      try { msg = (await r.json()).error; } catch (e) { /* not JSON */ }
      const err = new Error(msg); err.status = r.status; throw err;
    }
    if (!binary) return r.json();
    const info = JSON.parse(r.headers.get("X-Rendspace-Info") || "{}");
    return { data: await r.arrayBuffer(), info };
  }
  function say(text, ok) { const m = $("message"); m.textContent = text || ""; m.className = ok ? "ok" : ""; }

  // --- the view: which level and region the screen needs ---------------------------------------
  function viewGeometry() {
    const v = $("view"), dpr = window.devicePixelRatio || 1;
    const vw = v.clientWidth, vh = v.clientHeight, sp = S.space;
    if (S.vp.fitted) {
      S.vp.z = Math.min(vw / sp.width, vh / sp.height);
      S.vp.cx = sp.width / 2; S.vp.cy = sp.height / 2;
    }
    const z = S.vp.z;
    const x0 = Math.max(0, S.vp.cx - vw / (2 * z)), x1 = Math.min(sp.width, S.vp.cx + vw / (2 * z));
    const y0 = Math.max(0, S.vp.cy - vh / (2 * z)), y1 = Math.min(sp.height, S.vp.cy + vh / (2 * z));
    const nl = sp.levels.length;
    let k = Math.floor(Math.log2(Math.max(1 / (z * dpr), 1)) + 1e-9);
    k = Math.max(0, Math.min(k, nl - 1));
    const lv = sp.levels[k], f = Math.pow(2, k);
    const rx = Math.max(0, Math.floor(x0 / f)), ry = Math.max(0, Math.floor(y0 / f));
    const rw = Math.max(1, Math.min(lv.width, Math.ceil(x1 / f)) - rx);
    const rh = Math.max(1, Math.min(lv.height, Math.ceil(y1 / f)) - ry);
    return { level: k, region: [rx, ry, rw, rh], f, z, vw, vh };
  }
  function setText(el, text) { if (el.textContent !== text) el.textContent = text; }
  function setStyle(el, key, value) { if (el.style[key] !== value) el.style[key] = value; }
  function placeCanvas(c, g) {        // only what changed: a restyle per frame costs a layout
    const s = g.z * g.f;
    const left = (g.region[0] * g.f - S.vp.cx) * g.z + g.vw / 2;
    const top = (g.region[1] * g.f - S.vp.cy) * g.z + g.vh / 2;
    setStyle(c, "transform", `translate(${left}px, ${top}px) scale(${s})`);
    setStyle(c, "width", `${g.region[2]}px`); setStyle(c, "height", `${g.region[3]}px`);
    if (c.classList.contains("pixelated") !== s > 1.01) c.classList.toggle("pixelated", s > 1.01);
    setText($("zoom"), `${(100 * g.z * (window.devicePixelRatio || 1)).toFixed(0)} %`);
    setText($("level"), `level ${g.level} (${g.region[2]}×${g.region[3]})`);
  }

  // --- rendering: one in flight, the newest state next ----------------------------------------
  // While things move, server frames travel as JPEG (a tenth of the bytes: the browser's
  // loopback transfer, not the mix, bounds the frame rate); once nothing has changed for
  // REFINE_MS the exact RGBA8 frame replaces it.
  const REFINE_MS = 150;
  function changed() { S.version += 1; S.lastChange = performance.now(); scheduleRender(); return S.version; }
  function whenShown(v) {
    return new Promise((resolve, reject) => {
      if (S.shown >= v) resolve(); else S.waiters.push({ v, resolve, reject });
    });
  }
  // One frame in flight; when it is shown the newest state is sent, so a drag never queues
  // stale frames. (Two in flight measured no faster on 2 cores; the code keeps frames in order
  // either way: a frame older than the one on screen is dropped.)
  const IN_FLIGHT = 1;
  function scheduleRender() {
    const limit = IN_FLIGHT;
    while (S.inflight < limit && S.requested < S.version) {
      const v = S.version;
      S.requested = v; S.inflight += 1; S.busy = true;
      renderOne(v).finally(() => {
        S.inflight -= 1; S.busy = S.inflight > 0;
        scheduleRender();
        if (!S.inflight && S.shown >= S.version && !S.exact) {
          clearTimeout(S.refineTimer); S.refineTimer = setTimeout(refine, REFINE_MS);
        }
      });
    }
  }
  function settle(v, err) {
    S.waiters = S.waiters.filter((w) => {
      if (w.v > v) return true;
      if (err) w.reject(err); else w.resolve();
      return false;
    });
  }
  async function renderOne(v) {
    const look = lookObject(), g = viewGeometry();
    // JPEG frames carry sRGB-encoded codes only: Display P3 frames always travel exact
    const fast = S.path === "server" && S.display === "srgb" && performance.now() - (S.lastChange || 0) < REFINE_MS;
    try {
      const t0 = performance.now();
      if (S.path === "gpu") {
        await GPU.render(look, g);
      } else {
        const draw = await serverFrame(look, g, fast ? "jpeg" : "rgba8");
        if (v <= S.shown) return;             // a newer frame is on screen already
        draw();
      }
      const ms = performance.now() - t0;
      S.timing[S.path] = ms;
      if (!(S.timingShown > performance.now() - 250)) {   // a few times a second is enough
        S.timingShown = performance.now(); setText($("timing"), `${ms.toFixed(1)} ms a frame (${S.path})`);
      }
      S.shown = v; S.exact = !fast; S.last = { look, g }; S.frames = (S.frames || 0) + 1;
      settle(v);
    } catch (e) {
      if (e.gpuLimit && S.path === "gpu") {     // this view does not fit the GPU: the server draws it
        S.path = "server"; GPU.key = null; GPU.comp = null; GPU.layers = 0;
        $("path-info").textContent = `server (numba) — WebGL2: ${e.message}`;
        say(`WebGL2: ${e.message}; the server draws instead`, true);   // a server error replaces it
        await renderOne(v);
        return;
      }
      say(e.message);
      if (v > S.shown) { S.shown = v; S.exact = true; }
      settle(v, e);
    }
  }
  async function refine() {    // the exact frame of what is shown, once things stand still
    if (S.exact || S.inflight || S.shown < S.version || S.path !== "server") return;
    const v = S.shown;
    S.inflight += 1; S.busy = true;
    try {
      const draw = await serverFrame(lookObject(), viewGeometry(), "rgba8");
      if (S.shown === v && S.version === v) { draw(); S.exact = true; }
    } catch (e) { say(e.message); S.exact = true; }
    S.inflight -= 1; S.busy = S.inflight > 0;
    scheduleRender();
  }
  // The codes are encoded for the chosen display; the canvas is told which, so a P3 screen shows
  // Display P3 codes as P3 (a canvas's colour space is fixed at its first context: a new one).
  function canvasSpace(display) { return display === "display-p3" ? "display-p3" : "srgb"; }
  function canvas2d(space) {
    let c = $("picture2d");
    if ((c.dataset.space || "srgb") !== space) {
      const fresh = c.cloneNode(false); fresh.dataset.space = space; c.replaceWith(fresh); c = fresh;
    }
    return c;
  }
  async function serverRender(look, g, format) { (await serverFrame(look, g, format))(); }
  async function serverFrame(look, g, format) {     // fetch and decode; returns the drawing step
    const req = Object.assign({}, look, { level: g.level, region: g.region, view: S.view, display: S.display, format: format || "rgba8" });
    const { data, info } = await api("/api/frame", req, true);
    const bmp = req.format === "jpeg" ? await createImageBitmap(new Blob([data], { type: "image/jpeg" })) : null;
    const space = canvasSpace(req.display);
    return () => {
      const c = canvas2d(space);
      if (c.width !== g.region[2] || c.height !== g.region[3]) { c.width = g.region[2]; c.height = g.region[3]; }
      const ctx = c.getContext("2d", { colorSpace: space });
      if (bmp) { ctx.drawImage(bmp, 0, 0); bmp.close(); }
      else ctx.putImageData(new ImageData(new Uint8ClampedArray(data), g.region[2], g.region[3], { colorSpace: space }), 0, 0);
      c.hidden = false; $("picturegl").hidden = true;
      placeCanvas(c, g);
      showStats(info.clipped, info.shares);
    };
  }
  function showStats(clipped, shares) {
    setText($("clipped"), clipped === undefined || clipped === null ? "clipped —" : `clipped ${(100 * clipped).toFixed(2)} %`);
    S.clipped = clipped; S.shares = shares;
    const names = S.space.names;
    for (const L of S.lights) {
      const el = document.querySelector(`[data-light="${CSS.escape(L.name)}"] .share`);
      const i = names.indexOf(L.name);
      if (el) setText(el, shares ? `${(100 * shares[i]).toFixed(1)} %` : "—");
    }
    if (S.day) {
      const el = document.querySelector(`#daylight .share`);
      if (el) setText(el, shares ? `${(100 * S.day.names.reduce((a, n) => a + shares[names.indexOf(n)], 0)).toFixed(1)} %` : "—");
    }
  }

  // --- WebGL2 path ----------------------------------------------------------------------------
  const GPU = {
    gl: null, key: null, n: 0, w: 0, h: 0,
    init() {
      if (this.gl !== null) return !!this.gl;
      const c = $("picturegl");
      const gl = c.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true, premultipliedAlpha: false });
      if (!gl || !gl.getExtension("EXT_color_buffer_float")) { this.gl = false; return false; }
      this.gl = gl;
      const vs = `#version 300 es
        in vec2 p; void main() { gl_Position = vec4(p, 0.0, 1.0); }`;
      const mixFs = `#version 300 es
        precision highp float; precision highp int; precision highp sampler2DArray;
        uniform sampler2DArray uB; uniform highp sampler2D uW; uniform int uN; out vec4 o;
        void main() {
          ivec2 p = ivec2(gl_FragCoord.xy); vec3 acc = vec3(0.0);
          for (int n = 0; n < uN; n++) {
            mat3 M = mat3(texelFetch(uW, ivec2(0, n), 0).rgb, texelFetch(uW, ivec2(1, n), 0).rgb,
                          texelFetch(uW, ivec2(2, n), 0).rgb);
            acc += M * texelFetch(uB, ivec3(p, n), 0).rgb;
          }
          o = vec4(acc, 1.0);
        }`;
      // a compressed space: per row, each slot's tile t; its components j weighted by
      // W'_tj = V_tᵀ W (texel (3j + c, t) = column c), summed over the slots (session.factors)
      const mixCFs = `#version 300 es
        precision highp float; precision highp int; precision highp sampler2DArray; precision highp isampler2D;
        uniform sampler2DArray uB; uniform highp sampler2D uW; uniform isampler2D uR;
        uniform int uK; uniform int uS; out vec4 o;
        void main() {
          ivec2 p = ivec2(gl_FragCoord.xy); vec3 acc = vec3(0.0);
          for (int s = 0; s < uS; s++) {
            int t = texelFetch(uR, ivec2(s, p.y), 0).r;
            if (t < 0) continue;
            for (int j = 0; j < uK; j++) {
              mat3 M = mat3(texelFetch(uW, ivec2(3 * j, t), 0).rgb, texelFetch(uW, ivec2(3 * j + 1, t), 0).rgb,
                            texelFetch(uW, ivec2(3 * j + 2, t), 0).rgb);
              acc += M * texelFetch(uB, ivec3(p, s * uK + j), 0).rgb;
            }
          }
          o = vec4(acc, 1.0);
        }`;
      const dispFs = `#version 300 es
        precision highp float; precision highp int;
        uniform highp sampler2D uF; uniform mat3 uD; uniform int uH; out vec4 o;
        vec3 enc(vec3 x) { return mix(12.92 * x, 1.055 * pow(x, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), x)); }
        void main() {
          ivec2 p = ivec2(gl_FragCoord.xy);
          vec3 v = clamp(uD * texelFetch(uF, ivec2(p.x, uH - 1 - p.y), 0).rgb, 0.0, 1.0);
          o = vec4(enc(v), 1.0);
        }`;
      const prog = (fs) => {
        const P = gl.createProgram();
        for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
          const sh = gl.createShader(type); gl.shaderSource(sh, src); gl.compileShader(sh);
          if (!gl.getShaderParameter(sh, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(sh));
          gl.attachShader(P, sh);
        }
        gl.bindAttribLocation(P, 0, "p"); gl.linkProgram(P);
        if (!gl.getProgramParameter(P, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(P));
        return P;
      };
      this.mixP = prog(mixFs); this.mixCP = prog(mixCFs); this.dispP = prog(dispFs);
      const buf = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, buf);
      gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 3, -1, -1, 3]), gl.STATIC_DRAW);
      gl.enableVertexAttribArray(0); gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
      this.basisT = gl.createTexture(); this.wT = gl.createTexture(); this.fT = gl.createTexture();
      this.rT = gl.createTexture();
      this.fb = gl.createFramebuffer();
      this.maxTex = gl.getParameter(gl.MAX_TEXTURE_SIZE); this.maxLayers = gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS);
      const cap = Number(new URLSearchParams(location.search).get("gpu-layers"));   // a lower cap (tests)
      if (cap >= 1) this.maxLayers = Math.min(this.maxLayers, cap);
      return true;
    },
    usable(g) {
      // a compressed space's layers are its components (checked when they arrive), not its lights
      return this.init() && (S.space.compressed || S.space.names.length <= this.maxLayers) &&
        g.region[2] <= this.maxTex && g.region[3] <= this.maxTex;
    },
    async upload(g) {
      const key = `${g.level}:${g.region.join(",")}`;
      if (this.key === key) return;
      const gl = this.gl, [, , w, h] = g.region, n = S.space.names.length;
      const { data, info } = await api(`/api/basis?level=${g.level}&region=${g.region.join(",")}`, undefined, true);
      gl.bindTexture(gl.TEXTURE_2D_ARRAY, this.basisT);
      gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
      if (info.compressed) {          // the components and V_t of the region's tiles, not N images
        const { k, slots, tiles } = info, L = slots * k;
        if (L > this.maxLayers) {
          const e = new Error(`${L} component layers exceed this GPU's ${this.maxLayers}`); e.gpuLimit = true; throw e;
        }
        const half = info.dtype === "float16", size = Math.max(L, 1) * w * h * 3;
        const stack = L ? (half ? new Uint16Array(data, 0, size) : new Float32Array(data, 0, size))
          : (half ? new Uint16Array(size) : new Float32Array(size));
        gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, half ? gl.RGB16F : gl.RGB32F, w, h, Math.max(L, 1), 0, gl.RGB,
                      half ? gl.HALF_FLOAT : gl.FLOAT, stack);
        const vAt = Math.ceil(L * w * h * 3 * (half ? 2 : 4) / 4) * 4;   // V after the padded stack
        const rows = new Int32Array(Math.max(slots, 1) * h).fill(-1);    // texel (s, row): the slot's tile
        for (const [t, sl, r0, nr] of info.pieces) for (let r = r0; r < r0 + nr; r++) rows[r * slots + sl] = t;
        gl.bindTexture(gl.TEXTURE_2D, this.rT);
        gl.texImage2D(gl.TEXTURE_2D, 0, gl.R32I, Math.max(slots, 1), h, 0, gl.RED_INTEGER, gl.INT, rows);
        for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
        this.comp = { k, slots, tiles, V: new Float32Array(data, vAt, tiles * n * k) };
        this.layers = L;
        gl.bindTexture(gl.TEXTURE_2D_ARRAY, this.basisT);
      } else {
        gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, gl.RGB16F, w, h, n, 0, gl.RGB, gl.HALF_FLOAT, new Uint16Array(data));
        this.comp = null; this.layers = n;
      }
      for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D_ARRAY, p, gl.NEAREST);
      gl.bindTexture(gl.TEXTURE_2D, this.fT);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, w, h, 0, gl.RGBA, gl.FLOAT, null);
      for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
      gl.bindFramebuffer(gl.FRAMEBUFFER, this.fb);
      gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.fT, 0);
      if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE) throw new Error("float framebuffer incomplete");
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      this.key = key; this.n = n; this.w = w; this.h = h;
    },
    async render(look, g) {
      const req = Object.assign({}, look, { display: S.display });
      const [res] = await Promise.all([api("/api/resolve", S.view === "as-shot" ? Object.assign({}, req, { weights: {}, only: null }) : req), this.upload(g)]);
      const gl = this.gl, n = this.n, w = this.w, h = this.h;
      const C = this.comp;
      let W, tw, th;
      if (C) {                                    // W'_tj = Σ_n V[t, n, j] W_n; texel (3j + c, t) = column c
        const { k, tiles, V } = C;
        tw = 3 * Math.max(k, 1); th = Math.max(tiles, 1); W = new Float32Array(tw * th * 3);
        const acc = new Float64Array(9 * k);      // one tile's W'_tj, j-major, row-major 3×3
        for (let t = 0; t < tiles; t++) {
          acc.fill(0);
          res.matrices.forEach((m, i) => {          // V[t, i, :] is contiguous
            for (let j = 0; j < k; j++) { const v = V[(t * n + i) * k + j]; if (v !== 0) for (let e = 0; e < 9; e++) acc[9 * j + e] += v * m[e]; }
          });
          for (let j = 0; j < k; j++) for (let c = 0; c < 3; c++) for (let r = 0; r < 3; r++) W[((t * tw) + 3 * j + c) * 3 + r] = acc[9 * j + r * 3 + c];
        }
      } else {                                    // texel (j, n) = column j of W_n
        tw = 3; th = n; W = new Float32Array(n * 9);
        res.matrices.forEach((m, i) => { for (let j = 0; j < 3; j++) for (let r = 0; r < 3; r++) W[i * 9 + j * 3 + r] = m[r * 3 + j]; });
      }
      gl.bindTexture(gl.TEXTURE_2D, this.wT);
      gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGB32F, tw, th, 0, gl.RGB, gl.FLOAT, W);
      for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
      // pass 1: the linear mix into the float framebuffer
      gl.bindFramebuffer(gl.FRAMEBUFFER, this.fb); gl.viewport(0, 0, w, h);
      const P = C ? this.mixCP : this.mixP;
      gl.useProgram(P);
      gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D_ARRAY, this.basisT);
      gl.activeTexture(gl.TEXTURE1); gl.bindTexture(gl.TEXTURE_2D, this.wT);
      gl.uniform1i(gl.getUniformLocation(P, "uB"), 0);
      gl.uniform1i(gl.getUniformLocation(P, "uW"), 1);
      if (C) {
        gl.activeTexture(gl.TEXTURE2); gl.bindTexture(gl.TEXTURE_2D, this.rT);
        gl.uniform1i(gl.getUniformLocation(P, "uR"), 2);
        gl.uniform1i(gl.getUniformLocation(P, "uK"), C.k);
        gl.uniform1i(gl.getUniformLocation(P, "uS"), C.k ? C.slots : 0);
      } else {
        gl.uniform1i(gl.getUniformLocation(P, "uN"), n);
      }
      gl.drawArrays(gl.TRIANGLES, 0, 3);
      gl.activeTexture(gl.TEXTURE0);
      // pass 2: exposure, display primaries, clip, sRGB transfer onto the canvas
      const c = $("picturegl");
      if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
      gl.bindFramebuffer(gl.FRAMEBUFFER, null); gl.viewport(0, 0, w, h);
      if ("drawingBufferColorSpace" in gl) gl.drawingBufferColorSpace = canvasSpace(S.display);
      gl.useProgram(this.dispP);
      gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D, this.fT);
      gl.uniform1i(gl.getUniformLocation(this.dispP, "uF"), 0);
      gl.uniform1i(gl.getUniformLocation(this.dispP, "uH"), h);
      const D = res.display_matrix.flat().map((v) => v * res.exposure_scale);
      gl.uniformMatrix3fv(gl.getUniformLocation(this.dispP, "uD"), true, new Float32Array(D));
      gl.drawArrays(gl.TRIANGLES, 0, 3);
      const px = new Uint8Array(4); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px); // waits for the GPU
      c.hidden = false; $("picture2d").hidden = true;
      placeCanvas(c, g);
      this.D = D;
      showStats(undefined, res.shares);
      clearTimeout(this.clipTimer);
      this.clipTimer = setTimeout(() => this.countClipped(), 150);
    },
    readLinear() {
      const gl = this.gl, w = this.w, h = this.h;
      gl.bindFramebuffer(gl.FRAMEBUFFER, this.fb);
      const rgba = new Float32Array(w * h * 4);
      gl.readPixels(0, 0, w, h, gl.RGBA, gl.FLOAT, rgba);
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
      const out = new Float32Array(w * h * 3);
      for (let i = 0, j = 0; i < rgba.length; i += 4, j += 3) { out[j] = rgba[i]; out[j + 1] = rgba[i + 1]; out[j + 2] = rgba[i + 2]; }
      return { width: w, height: h, data: out };
    },
    countClipped() {        // after a drag settles: the same count the server path reports
      if (S.path !== "gpu" || !this.D) return;
      const { data } = this.readLinear(), D = this.D;
      let clip = 0;
      for (let i = 0; i < data.length; i += 3) {
        for (let r = 0; r < 3; r++) {
          const v = D[r * 3] * data[i] + D[r * 3 + 1] * data[i + 1] + D[r * 3 + 2] * data[i + 2];
          if (v > 1 || v < 0) { clip++; break; }
        }
      }
      showStats(clip / (data.length / 3), S.shares);
    },
  };

  async function choosePath() {
    const g = viewGeometry(), look = lookObject();
    const time = async (fn) => { const t = []; for (let i = 0; i < 3; i++) { const t0 = performance.now(); await fn(); t.push(performance.now() - t0); } return t.sort((a, b) => a - b)[1]; };
    S.timing.server = await time(() => serverRender(look, g));
    let gpu = null;
    // a compressed space uploads components (≤ float32), slots × rank layers, not N images
    const cmp = S.space.compressed;
    const bytes = (cmp ? 12 * cmp.max_rank * Math.max(1, cmp.slots[g.level]) : 6 * S.space.names.length) * g.region[2] * g.region[3];
    if (S.pathWanted !== "server" && bytes <= (512 << 20)) {
      try { if (GPU.usable(g)) { await GPU.upload(g); gpu = await time(() => GPU.render(look, g)); } } catch (e) { gpu = null; say(`WebGL2: ${e.message}`); }
    }
    S.timing.gpu = gpu;
    S.measured = { server: S.timing.server, gpu };   // what the choice was made on (timing moves on)
    if (S.pathWanted === "gpu" && gpu !== null) S.path = "gpu";
    else if (S.pathWanted === "server" || gpu === null) S.path = "server";
    else S.path = gpu < S.timing.server ? "gpu" : "server";
    $("path").value = S.pathWanted;
    const fmt = (v) => (v === null ? "n/a" : `${v.toFixed(1)} ms`);
    $("path-info").textContent = `${S.path === "gpu" ? "GPU (WebGL2)" : "server (numba)"} — server ${fmt(S.timing.server)}, GPU ${fmt(gpu)}`;
    S.shown = -1;
    return whenShown(changed());
  }

  // --- panels ---------------------------------------------------------------------------------
  function el(tag, attrs, ...kids) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) { if (k === "class") e.className = v; else if (k.startsWith("on")) e.addEventListener(k.slice(2), v); else e.setAttribute(k, v); }
    for (const k of kids) e.append(k);
    return e;
  }
  function evOf(L) { return L.gain === 0 ? -Infinity : Math.log2(Math.abs(L.gain)); }
  function buildLights(thumbs) {
    const box = $("lights"); box.textContent = "";
    box.hidden = !S.lights.length;          // a sky-patch space may have no other lights
    box.append(el("h3", {}, `Lights (${S.lights.length})`));
    S.lights.forEach((L) => {
      const i = S.space.names.indexOf(L.name);
      const strip = el("div", { class: "light", "data-light": L.name });
      const cv = el("canvas", { width: S.space.thumbnail.width, height: S.space.thumbnail.height });
      if (thumbs) {
        const t = S.space.thumbnail, sz = t.width * t.height * 4;
        cv.getContext("2d").putImageData(new ImageData(new Uint8ClampedArray(thumbs, i * sz, sz), t.width, t.height), 0, 0);
      }
      const body = el("div", {});
      const on = el("input", { type: "checkbox", "data-control": "on" });
      const solo = el("button", { "data-control": "solo", title: "solo: only the soloed lights" }, "S");
      const neg = el("button", { "data-control": "negate", title: "negate (needs 'allow negative')" }, "±");
      const evR = el("input", { type: "range", min: "-10", max: "6", step: "0.05", "data-control": "stops" });
      const evN = el("input", { type: "number", step: "0.05", "data-control": "stops-num" });
      const lin = el("input", { type: "number", step: "any", "data-control": "linear" });
      const mode = el("select", { "data-control": "colour" }, el("option", { value: "none" }, "white"), el("option", { value: "kelvin" }, "Kelvin"), el("option", { value: "rgb" }, "RGB"), el("option", { value: "fixed" }, "from look"));
      const kR = el("input", { type: "range", min: "1000", max: "25000", step: "50", "data-control": "kelvin" });
      const kN = el("input", { type: "number", min: "1000", max: "25000", step: "50", "data-control": "kelvin-num" });
      const rgb = [0, 1, 2].map((c) => el("input", { type: "number", step: "0.01", "data-control": `rgb${c}` }));
      const kRow = el("div", { class: "row" }, kR, kN, "K");
      const rgbRow = el("div", { class: "row" }, "R", rgb[0], "G", rgb[1], "B", rgb[2]);
      const sync = () => {
        on.checked = L.on; solo.classList.toggle("on", S.solo.has(L.name));
        neg.classList.toggle("on", L.gain < 0); neg.disabled = !S.allowNegative;
        const ev = evOf(L); evR.value = Number.isFinite(ev) ? ev : -10; evN.value = Number.isFinite(ev) ? ev.toFixed(2) : "";
        lin.value = String(+L.gain.toPrecision(6)); mode.value = L.mode; mode.options[3].disabled = !L.fixed;
        kR.value = L.kelvin; kN.value = L.kelvin; rgb.forEach((e, c) => { e.value = L.rgb[c]; });
        kRow.hidden = L.mode !== "kelvin"; rgbRow.hidden = L.mode !== "rgb";
        strip.classList.toggle("off", !L.on);
      };
      L.sync = sync;
      const act = (fn) => (e) => { fn(e); sync(); changed(); };
      on.addEventListener("change", act(() => { L.on = on.checked; }));
      solo.addEventListener("click", act(() => { if (S.solo.has(L.name)) S.solo.delete(L.name); else S.solo.add(L.name); syncAll(); }));
      neg.addEventListener("click", act(() => { if (S.allowNegative) L.gain = -L.gain; }));
      const setEv = (v) => { const ev = Number(v); if (Number.isFinite(ev)) L.gain = Math.sign(L.gain || 1) * (ev === 0 ? 1 : Math.pow(2, ev)); };
      evR.addEventListener("input", act(() => setEv(evR.value)));
      evN.addEventListener("change", act(() => setEv(evN.value)));
      lin.addEventListener("change", act(() => {
        const v = Number(lin.value);
        if (!Number.isFinite(v)) return say(`${L.name}: not a number`);
        if (v < 0 && !S.allowNegative) return say("negative weights need 'allow negative weights'");
        L.gain = v; say("");
      }));
      mode.addEventListener("change", act(() => { L.mode = mode.value; }));
      kR.addEventListener("input", act(() => { L.kelvin = Number(kR.value); }));
      kN.addEventListener("change", act(() => { const v = Number(kN.value); if (v >= 1000 && v <= 25000) L.kelvin = v; }));
      rgb.forEach((e, c) => e.addEventListener("change", act(() => {
        const v = Number(e.value);
        if (Number.isFinite(v) && (v >= 0 || S.allowNegative)) L.rgb[c] = v;
      })));
      body.append(
        el("div", {}, el("span", { class: "name" }, L.name), ` ${L.kind}`, el("span", { class: "share" }, "—")),
        el("div", { class: "row" }, el("label", {}, on, " on"), solo, neg, "linear", lin),
        el("div", { class: "row" }, evR, evN, "EV"),
        el("div", { class: "row" }, "colour", mode), kRow, rgbRow);
      strip.append(cv, body); box.append(strip); sync();
    });
  }
  function syncAll() { S.lights.forEach((L) => L.sync && L.sync()); if (S.day && S.day.sync) S.day.sync(); syncGlobal(); }
  function syncGlobal() {
    const val = (el, v) => { if (el.value !== String(v)) el.value = v; };
    val($("exposure"), S.exposure); val($("exposure-num"), S.exposure);
    val($("display"), S.display); if ($("allow-negative").checked !== S.allowNegative) $("allow-negative").checked = S.allowNegative;
    $("before-after").classList.toggle("on", S.view === "as-shot");
  }

  // --- daylight -------------------------------------------------------------------------------
  function pad(n) { return String(n).padStart(2, "0"); }
  function dayParams() {
    const d = S.day, t = `${d.date}T${pad(Math.floor(d.minutes / 60))}:${pad(d.minutes % 60)}:00${d.offset}`;
    const p = { time: t, latitude: d.lat, longitude: d.lon, elevation: d.elevation, sky: d.sky, cloudiness: d.cloudiness, order: d.order };
    if (S.space.daylight.kind === "patches") p.sun_irradiance = d.irradiance;
    return p;
  }
  async function updateDaylight() {
    const d = S.day;
    S.pending = (S.pending || 0) + 1;
    const seq = S.daySeq = (S.daySeq || 0) + 1;
    try {
      const r = await api("/api/daylight", dayParams());
      if (seq !== S.daySeq) return S.version;     // a newer request is on its way: drop this one
      d.weights = r.weights; d.source = "steered";
      const sun = r.sun, elev = sun.elevation !== undefined ? sun.elevation : 90 - Math.acos(sun.direction[2]) * 180 / Math.PI;
      $("sun-info").textContent = `sun elevation ${elev.toFixed(1)}°${sun.azimuth !== undefined ? `, azimuth ${sun.azimuth.toFixed(1)}°` : ""} — ${r.method || "off"}${r.steering ? `, rank ${r.steering.rank}/${r.steering.needed}` : ""}`;
      $("sun-warn").textContent = r.warnings.join("; ");
      say("");
    } catch (e) { if (seq === S.daySeq) say(e.message); } finally { S.pending -= 1; }
    return changed();
  }
  function buildDaylight(look) {
    const info = S.space.daylight, box = $("daylight");
    if (!info.kind) return;
    const names = info.kind === "patches" ? info.patch_lights : info.sun_lights;
    const site = info.site || {};
    const saved = (look.mixer && look.mixer.daylight) || {};
    const tm = /^(\d{4}-\d{2}-\d{2})T(\d{2}):(\d{2})(?::\d{2})?([+-]\d{2}:\d{2}|Z)$/.exec(saved.time || "");
    const lon = saved.longitude !== undefined ? saved.longitude : (site.longitude !== undefined ? site.longitude : 0);
    const off = Math.round(lon / 15), offs = `${off < 0 ? "-" : "+"}${pad(Math.abs(off))}:00`;
    S.day = {
      names, on: look.mixer ? look.mixer.daylight_on !== false : true, ev: look.mixer && look.mixer.daylight_ev ? look.mixer.daylight_ev : 0,
      date: tm ? tm[1] : "2026-06-21", minutes: tm ? 60 * Number(tm[2]) + Number(tm[3]) : 12 * 60, offset: tm ? (tm[4] === "Z" ? "+00:00" : tm[4]) : offs,
      lat: saved.latitude !== undefined ? saved.latitude : (site.latitude !== undefined ? site.latitude : 48.85),
      lon, elevation: saved.elevation || site.elevation || 0, sky: saved.sky || "clear", cloudiness: saved.cloudiness || 0,
      order: Math.min(saved.order || 2, info.max_order), irradiance: saved.sun_irradiance || 0,
      weights: Object.fromEntries(names.map((n) => [n, typeof look.weights[n] === "number" ? look.weights[n] : 1])), source: "look",
    };
    const d = S.day;
    box.hidden = false; box.textContent = "";
    const bound = [];
    const input = (attrs, key, parse, after) => {
      const e = el("input", attrs);
      e.value = d[key]; bound.push([e, key]);
      e.addEventListener(attrs.type === "range" ? "input" : "change", () => { const v = parse(e.value); if (v !== null) { d[key] = v; if (after) after(); updateDaylight(); } });
      return e;
    };
    const num = (v) => (Number.isFinite(Number(v)) && v !== "" ? Number(v) : null);
    const timeText = el("span", {});
    const showTime = () => { timeText.textContent = `${pad(Math.floor(d.minutes / 60))}:${pad(d.minutes % 60)}`; };
    const skySel = el("select", { "data-control": "sky" }, ...info.skies.map((s) => el("option", { value: s }, s)));
    skySel.value = d.sky; skySel.addEventListener("change", () => { d.sky = skySel.value; updateDaylight(); });
    const onB = el("input", { type: "checkbox", "data-control": "daylight-on" }); onB.checked = d.on;
    onB.addEventListener("change", () => { d.on = onB.checked; changed(); });
    const evR = el("input", { type: "range", min: "-6", max: "6", step: "0.05", value: String(d.ev), "data-control": "daylight-ev" });
    evR.addEventListener("input", () => { d.ev = Number(evR.value); changed(); });
    box.append(
      el("h3", {}, info.kind === "patches" ? `Sky (${names.length} patches, daylight coefficients)` : `Daylight (${names.length} sun captures, steered)`, el("span", { class: "share" }, "—")),
      el("div", { class: "row" }, el("label", {}, onB, " on"), evR, "EV"),
      el("div", { class: "row" }, el("label", { class: "key" }, "Date"), input({ type: "date", "data-control": "date" }, "date", (v) => (/^\d{4}-\d{2}-\d{2}$/.test(v) ? v : null)),
        "UTC", input({ size: "6", "data-control": "utc-offset", title: "the zone of the date and time, ±HH:MM" }, "offset", (v) => (/^[+-]\d{2}:\d{2}$/.test(v) ? v : null))),
      el("div", { class: "row" }, el("label", { class: "key" }, "Time"), input({ type: "range", min: "0", max: "1435", step: "5", "data-control": "time" }, "minutes", (v) => Number(v), showTime), timeText),
      el("div", { class: "row" }, el("label", { class: "key" }, "Cloudiness"), input({ type: "range", min: "0", max: "1", step: "0.01", "data-control": "cloudiness" }, "cloudiness", num)),
      el("div", { class: "row" }, el("label", { class: "key" }, "Sky"), skySel,
        info.kind === "patches" ? el("span", {}, "sun E ", input({ type: "number", min: "0", step: "any", "data-control": "sun-irradiance" }, "irradiance", (v) => (num(v) !== null && num(v) >= 0 ? num(v) : null)))
          : el("span", {}, "order ", input({ type: "number", min: "1", max: String(info.max_order), step: "1", "data-control": "order", title: `steering order K (at most ${info.max_order} with ${names.length} captures)` }, "order", (v) => (Number.isInteger(Number(v)) && v >= 1 && v <= info.max_order ? Number(v) : null)))),
      el("div", { class: "row" }, el("label", { class: "key" }, "Site"), "lat", input({ type: "number", step: "any", "data-control": "lat" }, "lat", num), "lon", input({ type: "number", step: "any", "data-control": "lon" }, "lon", num)),
      el("div", { class: "row stats", id: "sun-info" }), el("div", { class: "row warn", id: "sun-warn" }));
    showTime();
    d.sync = () => {
      onB.checked = d.on; evR.value = d.ev; skySel.value = d.sky; showTime();
      for (const [e, key] of bound) if (e.value !== String(d[key])) e.value = d[key];
    };
  }

  // --- loading looks --------------------------------------------------------------------------
  function applyLook(look, opts) {
    for (const L of S.lights) if (look.weights[L.name] !== undefined) setWeight(L, look.weights[L.name]);
    if (S.day) {
      if (isSteered(look)) restoreSteering(look); else applyDayWeights(look);
    }
    if (look.exposure !== undefined) S.exposure = look.exposure;
    if (!(opts && opts.keepSolo)) {          // a whole look replaces these; set() keeps them
      S.extra = {};
      for (const k of ["output_matrix", "output_colour_space"]) if (look[k] !== undefined) S.extra[k] = look[k];
      S.solo.clear();
    }
  }

  // A look saved by the mixer records how its daylight weights were made (mixer.daylight, on,
  // ev, source): steered ones are recomputed from those settings (the same weights); any other
  // sun or patch weights (a FIT.json, set(), a hand-made look) are taken exactly as given.
  function isSteered(look) { return !!(look.mixer && look.mixer.source === "steered" && look.mixer.daylight); }
  function restoreSteering(look) {
    const d = S.day, p = look.mixer.daylight, m = look.mixer;
    const tm = /^(\d{4}-\d{2}-\d{2})T(\d{2}):(\d{2})(?::\d{2})?([+-]\d{2}:\d{2}|Z)$/.exec(p.time || "");
    if (tm) { d.date = tm[1]; d.minutes = 60 * Number(tm[2]) + Number(tm[3]); d.offset = tm[4] === "Z" ? "+00:00" : tm[4]; }
    for (const [k, key] of [["latitude", "lat"], ["longitude", "lon"], ["elevation", "elevation"], ["sky", "sky"],
      ["cloudiness", "cloudiness"], ["order", "order"], ["sun_irradiance", "irradiance"]]) if (p[k] !== undefined) d[key] = p[k];
    d.on = m.daylight_on !== false; d.ev = m.daylight_ev || 0;
    if (d.sync) d.sync();
    updateDaylight();
  }
  function applyDayWeights(look) {
    const d = S.day, given = d.names.filter((n) => typeof look.weights[n] === "number");
    if (!given.length) return;
    const g = Math.pow(2, d.ev);
    for (const n of d.names) {     // the current gain is baked in, so each weight is exactly its own
      if (given.includes(n)) d.weights[n] = look.weights[n];
      else d.weights[n] = !d.on ? 0 : (d.ev === 0 ? d.weights[n] : d.weights[n] * g);
    }
    d.ev = 0; d.on = true; d.source = "look"; S.daySeq = (S.daySeq || 0) + 1;   // drops a pending steer
    if (d.sync) d.sync();
  }

  // --- the test and scripting hook ------------------------------------------------------------
  window.rendspaceMixer = {
    ready: null,
    set(opts) {
      opts = opts || {};
      const names = new Set(S.space.names);
      for (const n of Object.keys(opts.weights || {})) if (!names.has(n)) return Promise.reject(new Error(`unknown light ${n}`));
      const touched = Object.keys(opts.weights || {});
      if (opts.weights) applyLook({ weights: opts.weights }, { keepSolo: true });
      if (opts.exposure !== undefined) S.exposure = Number(opts.exposure);
      if (opts.display !== undefined) S.display = opts.display;
      if (opts.view !== undefined) S.view = opts.view;
      for (const L of S.lights) if (touched.includes(L.name) && L.sync) L.sync();
      syncGlobal();
      return whenShown(changed());
    },
    async pixels() {
      await whenShown(S.version);
      const { look, g } = S.last;
      if (S.path === "gpu") return GPU.readLinear();
      const req = Object.assign({}, look, { level: g.level, region: g.region, view: S.view, display: S.display, format: "f32" });
      const { data } = await api("/api/frame", req, true);
      return { width: g.region[2], height: g.region[3], data: new Float32Array(data) };
    },
    look() { return lookObject(); },
    async idle() {        // resolves when every change so far is on screen
      await new Promise((r) => setTimeout(r, 30));   // let queued input events run first
      for (;;) {
        await whenShown(S.version).catch(() => {});
        if (!S.pending && !S.inflight && S.shown >= S.version && (S.exact || S.path !== "server")) return;
        await new Promise((r) => setTimeout(r, 15));
      }
    },
    state() {
      const g = S.last ? S.last.g : viewGeometry();
      return { path: S.path, exact: !!S.exact, frames: S.frames || 0, timing: S.timing, measured: S.measured, level: g.level, region: g.region, clipped: S.clipped, shares: S.shares, version: S.version, shown: S.shown, message: $("message").textContent,
               gpuLayers: GPU.layers || 0, gpuFactors: !!GPU.comp };
    },
    view(opts) {          // {fit: true} or {zoom: device px per image px, cx, cy}
      if (opts.fit) S.vp.fitted = true;
      else { S.vp.fitted = false; const dpr = window.devicePixelRatio || 1; S.vp.z = opts.zoom / dpr; if (opts.cx !== undefined) { S.vp.cx = opts.cx; S.vp.cy = opts.cy; } }
      return whenShown(changed());
    },
    usePath(p) { S.pathWanted = p; return choosePath(); },
    daylight(p) { Object.assign(S.day, p); S.day.sync(); return updateDaylight().then((v) => whenShown(v)); },
  };

  // --- wiring ---------------------------------------------------------------------------------
  function wire() {
    const exp = (v) => { const x = Number(v); if (Number.isFinite(x) && Math.abs(x) <= 64) { S.exposure = x; syncGlobal(); changed(); } };
    $("exposure").addEventListener("input", (e) => exp(e.target.value));
    $("exposure-num").addEventListener("change", (e) => exp(e.target.value));
    $("display").addEventListener("change", (e) => { S.display = e.target.value; changed(); });
    $("before-after").addEventListener("click", () => { S.view = S.view === "mix" ? "as-shot" : "mix"; syncGlobal(); changed(); });
    document.addEventListener("keydown", (e) => { if (e.key === "b" && e.target.tagName !== "INPUT") $("before-after").click(); });
    $("allow-negative").addEventListener("change", (e) => {
      S.allowNegative = e.target.checked;
      if (!S.allowNegative) for (const L of S.lights) { if (L.gain < 0) L.gain = -L.gain; L.rgb = L.rgb.map(Math.abs); }
      syncAll(); changed();
    });
    $("path").addEventListener("change", (e) => { S.pathWanted = e.target.value; choosePath(); });
    $("fit").addEventListener("click", () => { S.vp.fitted = true; changed(); });
    $("one").addEventListener("click", () => { viewGeometry(); S.vp.fitted = false; S.vp.z = 1 / (window.devicePixelRatio || 1); changed(); });
    const view = $("view");
    view.addEventListener("wheel", (e) => {
      e.preventDefault(); viewGeometry();
      const r = view.getBoundingClientRect(), mx = e.clientX - r.left - r.width / 2, my = e.clientY - r.top - r.height / 2;
      const z0 = S.vp.z, z1 = Math.min(8, Math.max(0.01, z0 * Math.pow(1.2, -e.deltaY / 100)));
      S.vp.cx += mx / z0 - mx / z1; S.vp.cy += my / z0 - my / z1; S.vp.z = z1; S.vp.fitted = false; changed();
    }, { passive: false });
    let drag = null;
    view.addEventListener("pointerdown", (e) => { viewGeometry(); drag = { x: e.clientX, y: e.clientY, cx: S.vp.cx, cy: S.vp.cy }; view.setPointerCapture(e.pointerId); });
    view.addEventListener("pointermove", (e) => { if (!drag) return; S.vp.fitted = false; S.vp.cx = drag.cx - (e.clientX - drag.x) / S.vp.z; S.vp.cy = drag.cy - (e.clientY - drag.y) / S.vp.z; changed(); });
    view.addEventListener("pointerup", () => { drag = null; });
    window.addEventListener("resize", () => changed());
    const fileOp = async (path, name, extra) => {
      const body = Object.assign({ name, look: lookObject() }, extra);
      try { return await api(path, body); } catch (e) {
        if (e.status === 409 && window.confirm(`${name} exists. Replace it?`)) return api(path, Object.assign(body, { overwrite: true }));
        throw e;
      }
    };
    $("save").addEventListener("click", async () => {
      try { const r = await fileOp("/api/save", $("save-name").value, {}); say(`saved ${r.path}`, true); } catch (e) { say(e.message); }
    });
    $("export").addEventListener("click", async () => {
      say("exporting at full resolution…", true);
      try { const r = await fileOp("/api/export", $("export-name").value, { display: S.display, half: $("export-half").checked }); say(`exported ${r.path} (${r.width}×${r.height}, ${(r.relight_seconds * 1000).toFixed(0)} ms)`, true); } catch (e) { say(e.message); }
    });
    $("open-look").addEventListener("change", async (e) => {
      const f = e.target.files[0]; if (!f) return;
      try { const look = await api("/api/open", { text: await f.text() }); applyLook(look); syncAll(); changed(); say(`opened ${f.name}`, true); } catch (err) { say(err.message); }
      e.target.value = "";
    });
  }

  async function start() {
    S.space = await api("/api/space");
    $("space-name").title = S.space.path;
    $("space-name").textContent = `${S.space.path.split("/").pop()} — ${S.space.names.length} lights, ${S.space.width}×${S.space.height}, ${S.space.colour_space}, ${S.space.storage}`;
    const look = S.space.look, skip = new Set([...S.space.daylight.sun_lights, ...S.space.daylight.patch_lights]);
    S.lights = S.space.names.map((n, i) => [n, S.space.kinds[i]]).filter(([n]) => !skip.has(n)).map(([n, k]) => lightFromWeight(n, k, look.weights[n]));
    S.exposure = look.exposure || 0;
    S.extra = {};
    for (const k of ["output_matrix", "output_colour_space"]) if (look[k] !== undefined) S.extra[k] = look[k];
    buildDaylight(look);
    wire();
    const thumbs = await api("/api/thumbs", undefined, true).then((r) => r.data).catch(() => null);
    buildLights(thumbs);
    syncAll();
    // as shot: start steered to the panel's default time; a look given on the command line keeps
    // its own daylight weights (or its saved steering)
    if (S.day) {
      if (!S.space.look_from_file) await updateDaylight();
      else if (isSteered(look)) { restoreSteering(look); await window.rendspaceMixer.idle(); }
      else applyDayWeights(look);
    }
    await choosePath();
  }
  window.rendspaceMixer.ready = start().catch((e) => { say(`cannot start: ${e.message}`); throw e; });
})();
