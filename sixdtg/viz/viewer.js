/* sixdtg viewer: a small self-contained 3-D viewer for the pages of sixdtg.viz.scene_pages.
 *
 * No dependencies and nothing fetched: the scene is the JSON block with id "sixdtg-data", typed
 * arrays as base64 ({"b64": ..., "dtype": "f4" | "u4" | "u2" | "u1"}). Renders with WebGL 1 when the
 * browser has it, else with canvas 2D (painter's algorithm: triangles, points and lines sorted by
 * depth, far first). Mouse: left drag orbits, right drag / shift+drag pans, wheel zooms, double click
 * resets. URL hash options: renderer=canvas|webgl, hide=<group or layer id>,..., show=...
 *
 * For tests the body carries: data-status ("ready" after the first frame), data-errors (uncaught
 * errors, recorded by the hook the page installs first), data-renderer ("webgl" | "canvas2d"),
 * data-webgl ("ok" | "unavailable" | "failed: ..." | "off"), data-layers, data-drawn-triangles /
 * -points / -lines (primitives of the last frame) and data-painted (fraction of sampled pixels that
 * differ from the background after the first frame), data-frames (frames drawn); window.sixdtgViewer
 * exposes the camera, the layers and redraw() for scripting.
 */
(function () {
  "use strict";
  var body = document.body;
  var BG = [0.965, 0.968, 0.976];
  var FOV = 45 * Math.PI / 180;
  var fail = window.sixdtgError || function (m) { body.setAttribute("data-errors", String(m)); };

  // --- data -------------------------------------------------------------------------------------
  var TYPES = { f4: Float32Array, u4: Uint32Array, u2: Uint16Array, u1: Uint8Array };

  function decode(a) {
    if (a === null || a === undefined) return null;
    if (!a.b64 && a.b64 !== "") return a;
    var bin = atob(a.b64), n = bin.length, u8 = new Uint8Array(n);
    for (var i = 0; i < n; i++) u8[i] = bin.charCodeAt(i);
    var T = TYPES[a.dtype];
    if (!T) throw new Error("sixdtg viewer: unknown dtype " + a.dtype);
    return T === Uint8Array ? u8 : new T(u8.buffer, 0, n / T.BYTES_PER_ELEMENT);
  }

  function parseHash() {
    var out = {};
    var h = (window.location.hash || "").replace(/^#/, "");
    h.split("&").forEach(function (kv) {
      if (!kv) return;
      var i = kv.indexOf("=");
      var k = decodeURIComponent(i < 0 ? kv : kv.slice(0, i));
      out[k] = i < 0 ? "" : decodeURIComponent(kv.slice(i + 1));
    });
    return out;
  }

  // --- small vector / matrix helpers (column-major 4x4, as WebGL wants) -------------------------
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function add(a, b) { return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]; }
  function scl(a, s) { return [a[0] * s, a[1] * s, a[2] * s]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function nrm(a) { var l = Math.sqrt(dot(a, a)) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }

  function mul(a, b) {
    var o = new Float32Array(16);
    for (var c = 0; c < 4; c++) for (var r = 0; r < 4; r++) {
      var s = 0;
      for (var k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      o[c * 4 + r] = s;
    }
    return o;
  }

  // --- layers -----------------------------------------------------------------------------------
  function prepare(L) {
    L.pos = decode(L.positions);
    L.nv = L.pos.length / 3;
    var col = decode(L.colors);
    var c = L.color || [128, 128, 128];
    if (!col) {
      col = new Uint8Array(L.nv * 3);
      for (var i = 0; i < L.nv; i++) { col[3 * i] = c[0]; col[3 * i + 1] = c[1]; col[3 * i + 2] = c[2]; }
    }
    L.col = col;
    if (L.type === "mesh") {
      L.idx = decode(L.indices);
      L.nprim = L.idx.length / 3;
      var fn = new Float32Array(L.nprim * 3), fc = new Uint8Array(L.nprim * 3);
      var P = L.pos, I = L.idx;
      for (var f = 0; f < L.nprim; f++) {
        var a = I[3 * f] * 3, b = I[3 * f + 1] * 3, d = I[3 * f + 2] * 3;
        var u = [P[b] - P[a], P[b + 1] - P[a + 1], P[b + 2] - P[a + 2]];
        var v = [P[d] - P[a], P[d + 1] - P[a + 1], P[d + 2] - P[a + 2]];
        var n = nrm(cross(u, v));
        fn[3 * f] = n[0]; fn[3 * f + 1] = n[1]; fn[3 * f + 2] = n[2];
        for (var j = 0; j < 3; j++) fc[3 * f + j] = col[I[3 * f] * 3 + j];
      }
      L.fnor = fn; L.fcol = fc;
    } else if (L.type === "lines") {
      L.nprim = L.nv / 2;
    } else {
      L.nprim = L.nv;
    }
    L.visible = L.visible !== false;
  }

  // --- camera -----------------------------------------------------------------------------------
  function Camera(data) {
    var b = data.bounds || [[-0.5, -0.5, -0.1], [0.5, 0.5, 0.4]];
    this.home = function () {
      var centre = scl(add(b[0], b[1]), 0.5);
      var radius = Math.max(0.05, 0.5 * Math.sqrt(dot(sub(b[1], b[0]), sub(b[1], b[0]))));
      var cv = data.camera;
      if (cv && cv.eye && cv.target) {
        var d = sub(cv.eye, cv.target), l = Math.sqrt(dot(d, d)) || 1;
        this.target = cv.target.slice();
        this.dist = l;
        this.yaw = Math.atan2(d[1], d[0]);
        this.pitch = Math.asin(Math.max(-1, Math.min(1, d[2] / l)));
      } else {
        this.target = centre;
        this.dist = 1.15 * radius / Math.sin(FOV / 2);
        this.yaw = -Math.PI / 3;
        this.pitch = 0.6;
      }
      this.radius = radius;
      this.clampPitch();
    };
    this.clampPitch = function () { this.pitch = Math.max(-1.55, Math.min(1.55, this.pitch)); };
    this.eye = function () {
      var cp = Math.cos(this.pitch);
      return add(this.target, scl([cp * Math.cos(this.yaw), cp * Math.sin(this.yaw), Math.sin(this.pitch)], this.dist));
    };
    // basis: s (right), u (up), f (forward, into the screen)
    this.basis = function () {
      var e = this.eye(), f = nrm(sub(this.target, e));
      var s = nrm(cross(f, [0, 0, 1])), u = cross(s, f);
      return { e: e, s: s, u: u, f: f };
    };
    this.view = function () {
      var B = this.basis(), e = B.e, s = B.s, u = B.u, f = B.f;
      return new Float32Array([s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
        -dot(s, e), -dot(u, e), dot(f, e), 1]);
    };
    this.planes = function () {
      var near = Math.max(1e-3, this.dist * 0.02), far = this.dist + 6 * this.radius + 1;
      return [near, far];
    };
    this.proj = function (aspect) {
      var p = this.planes(), n = p[0], fa = p[1], t = 1 / Math.tan(FOV / 2);
      return new Float32Array([t / aspect, 0, 0, 0, 0, t, 0, 0, 0, 0, (fa + n) / (n - fa), -1, 0, 0, 2 * fa * n / (n - fa), 0]);
    };
    this.home();
  }

  // --- WebGL renderer ---------------------------------------------------------------------------
  var VS = "attribute vec3 aPos; attribute vec3 aNor; attribute vec3 aCol;" +
    "uniform mat4 uMVP; uniform vec3 uLight; uniform float uShade; uniform float uSize; varying vec3 vCol;" +
    "void main() { gl_Position = uMVP * vec4(aPos, 1.0); gl_PointSize = uSize;" +
    " float l = 1.0; if (uShade > 0.5) { l = 0.35 + 0.65 * abs(dot(normalize(aNor), uLight)); }" +
    " vCol = aCol * l; }";
  var FS = "precision mediump float; varying vec3 vCol; void main() { gl_FragColor = vec4(vCol, 1.0); }";

  function GLRenderer(canvas, layers) {
    var gl = canvas.getContext("webgl", { antialias: true, preserveDrawingBuffer: true }) ||
      canvas.getContext("experimental-webgl", { antialias: true, preserveDrawingBuffer: true });
    if (!gl) { this.unavailable = true; return; }
    function shader(type, src) {
      var s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error("shader: " + gl.getShaderInfoLog(s));
      return s;
    }
    var prog = gl.createProgram();
    gl.attachShader(prog, shader(gl.VERTEX_SHADER, VS));
    gl.attachShader(prog, shader(gl.FRAGMENT_SHADER, FS));
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error("program: " + gl.getProgramInfoLog(prog));
    var loc = {
      pos: gl.getAttribLocation(prog, "aPos"), nor: gl.getAttribLocation(prog, "aNor"),
      col: gl.getAttribLocation(prog, "aCol"), mvp: gl.getUniformLocation(prog, "uMVP"),
      light: gl.getUniformLocation(prog, "uLight"), shade: gl.getUniformLocation(prog, "uShade"),
      size: gl.getUniformLocation(prog, "uSize")
    };
    function buffer(arr) {
      var b = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, b);
      gl.bufferData(gl.ARRAY_BUFFER, arr, gl.STATIC_DRAW);
      return b;
    }
    layers.forEach(function (L) {
      if (L.type === "mesh") {  // flat shading: one vertex per triangle corner
        var F = L.nprim, P = L.pos, I = L.idx;
        var p = new Float32Array(F * 9), n = new Float32Array(F * 9), c = new Uint8Array(F * 9);
        for (var f = 0; f < F; f++) for (var k = 0; k < 3; k++) {
          var vi = I[3 * f + k], o = 9 * f + 3 * k;
          for (var j = 0; j < 3; j++) {
            p[o + j] = P[3 * vi + j]; n[o + j] = L.fnor[3 * f + j]; c[o + j] = L.col[3 * vi + j];
          }
        }
        L.gl = { pos: buffer(p), nor: buffer(n), col: buffer(c), count: F * 3, mode: gl.TRIANGLES };
      } else {
        L.gl = { pos: buffer(L.pos), col: buffer(L.col), count: L.nv, mode: L.type === "lines" ? gl.LINES : gl.POINTS };
      }
    });
    var err = gl.getError();
    if (err !== gl.NO_ERROR && err !== gl.CONTEXT_LOST_WEBGL) throw new Error("WebGL error " + err + " while uploading");
    this.name = "webgl";
    this.draw = function (cam, opts) {
      var W = canvas.width, H = canvas.height;
      gl.viewport(0, 0, W, H);
      gl.clearColor(BG[0], BG[1], BG[2], 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      gl.enable(gl.DEPTH_TEST);
      gl.useProgram(prog);
      gl.uniformMatrix4fv(loc.mvp, false, mul(cam.proj(W / Math.max(1, H)), cam.view()));
      gl.uniform3fv(loc.light, new Float32Array(cam.basis().f));
      var counts = { mesh: 0, points: 0, lines: 0 };
      layers.forEach(function (L) {
        if (!L.visible) return;
        var g = L.gl;
        gl.bindBuffer(gl.ARRAY_BUFFER, g.pos);
        gl.enableVertexAttribArray(loc.pos);
        gl.vertexAttribPointer(loc.pos, 3, gl.FLOAT, false, 0, 0);
        gl.bindBuffer(gl.ARRAY_BUFFER, g.col);
        gl.enableVertexAttribArray(loc.col);
        gl.vertexAttribPointer(loc.col, 3, gl.UNSIGNED_BYTE, true, 0, 0);
        if (g.nor) {
          gl.bindBuffer(gl.ARRAY_BUFFER, g.nor);
          gl.enableVertexAttribArray(loc.nor);
          gl.vertexAttribPointer(loc.nor, 3, gl.FLOAT, false, 0, 0);
        } else {
          gl.disableVertexAttribArray(loc.nor);
          gl.vertexAttrib3f(loc.nor, 0, 0, 1);
        }
        gl.uniform1f(loc.shade, L.type === "mesh" ? 1 : 0);
        // meshes sit a little behind in depth: the points sampled on their surface stay on top
        if (L.type === "mesh") { gl.enable(gl.POLYGON_OFFSET_FILL); gl.polygonOffset(2.0, 4.0); }
        else gl.disable(gl.POLYGON_OFFSET_FILL);
        gl.uniform1f(loc.size, (L.type === "points" ? opts.pointSize * (L.size || 1) : 1) * opts.dpr);
        gl.drawArrays(g.mode, 0, g.count);
        counts[L.type] += L.nprim;
      });
      return counts;
    };
    this.painted = function () {
      var W = canvas.width, H = canvas.height, px = new Uint8Array(W * H * 4);
      gl.readPixels(0, 0, W, H, gl.RGBA, gl.UNSIGNED_BYTE, px);
      return paintedFraction(px, W, H);
    };
  }

  function paintedFraction(px, W, H) {
    var bg = [Math.round(BG[0] * 255), Math.round(BG[1] * 255), Math.round(BG[2] * 255)];
    var n = 0, hit = 0, step = Math.max(1, Math.floor(Math.sqrt(W * H / 20000)));
    for (var y = 0; y < H; y += step) for (var x = 0; x < W; x += step) {
      var o = 4 * (y * W + x);
      n++;
      if (Math.abs(px[o] - bg[0]) + Math.abs(px[o + 1] - bg[1]) + Math.abs(px[o + 2] - bg[2]) > 6) hit++;
    }
    return n ? hit / n : 0;
  }

  // --- canvas 2D renderer (painter's algorithm) -------------------------------------------------
  function CanvasRenderer(canvas, layers) {
    var ctx = canvas.getContext("2d");
    if (!ctx) throw new Error("neither WebGL nor canvas 2D is available");
    this.name = "canvas2d";
    var total = 0;
    layers.forEach(function (L) {
      L.sx = new Float32Array(L.nv); L.sy = new Float32Array(L.nv); L.sz = new Float32Array(L.nv);
      L.base = total; total += L.nprim;
    });
    var depth = new Float32Array(total), who = new Uint32Array(total), order = new Uint32Array(total);
    var owner = new Uint16Array(total);
    this.draw = function (cam, opts) {
      var W = canvas.width, H = canvas.height;
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.fillStyle = "rgb(" + Math.round(BG[0] * 255) + "," + Math.round(BG[1] * 255) + "," + Math.round(BG[2] * 255) + ")";
      ctx.fillRect(0, 0, W, H);
      var B = cam.basis(), e = B.e, s = B.s, u = B.u, f = B.f;
      var near = cam.planes()[0], foc = (H / 2) / Math.tan(FOV / 2), cx = W / 2, cy = H / 2;
      var m = 0, counts = { mesh: 0, points: 0, lines: 0 };
      var stride = opts.fast ? Math.max(1, Math.ceil(totalVisible() / 40000)) : 1;
      for (var li = 0; li < layers.length; li++) {
        var L = layers[li];
        if (!L.visible) continue;
        var P = L.pos, sx = L.sx, sy = L.sy, sz = L.sz;
        for (var i = 0; i < L.nv; i++) {
          var dx = P[3 * i] - e[0], dy = P[3 * i + 1] - e[1], dz = P[3 * i + 2] - e[2];
          var z = dx * f[0] + dy * f[1] + dz * f[2];
          sz[i] = z;
          var iz = z > near ? foc / z : 0;
          sx[i] = cx + (dx * s[0] + dy * s[1] + dz * s[2]) * iz;
          sy[i] = cy - (dx * u[0] + dy * u[1] + dz * u[2]) * iz;
        }
        var k, d, st = L.type === "mesh" ? 1 : stride;
        if (L.type === "mesh") {
          var I = L.idx;
          for (k = 0; k < L.nprim; k++) {
            var a = I[3 * k], b = I[3 * k + 1], c = I[3 * k + 2];
            if (sz[a] <= near || sz[b] <= near || sz[c] <= near) continue;
            depth[m] = (sz[a] + sz[b] + sz[c]) / 3; who[m] = k; owner[m] = li; m++;
          }
        } else if (L.type === "lines") {
          for (k = 0; k < L.nprim; k++) {
            if (sz[2 * k] <= near || sz[2 * k + 1] <= near) continue;
            depth[m] = (sz[2 * k] + sz[2 * k + 1]) / 2 - 1e-3; who[m] = k; owner[m] = li; m++;
          }
        } else {
          for (k = 0; k < L.nprim; k += st) {
            if (sz[k] <= near) continue;
            depth[m] = sz[k] - 1e-3; who[m] = k; owner[m] = li; m++;
          }
        }
      }
      var ord = order.subarray(0, m);
      for (var q = 0; q < m; q++) ord[q] = q;
      ord.sort(function (x, y) { return depth[y] - depth[x]; });
      var ps = opts.pointSize * opts.dpr, lw = 1.2 * opts.dpr;
      ctx.lineJoin = "round";
      for (q = 0; q < m; q++) {
        var p = ord[q], Lq = layers[owner[p]], j = who[p], X = Lq.sx, Y = Lq.sy, C;
        if (Lq.type === "mesh") {
          var Ii = Lq.idx, n0 = Lq.fnor, sh = 0.35 + 0.65 * Math.abs(n0[3 * j] * f[0] + n0[3 * j + 1] * f[1] + n0[3 * j + 2] * f[2]);
          C = Lq.fcol;
          var col = "rgb(" + ((C[3 * j] * sh) | 0) + "," + ((C[3 * j + 1] * sh) | 0) + "," + ((C[3 * j + 2] * sh) | 0) + ")";
          var A = Ii[3 * j], Bv = Ii[3 * j + 1], Cv = Ii[3 * j + 2];
          ctx.beginPath();
          ctx.moveTo(X[A], Y[A]); ctx.lineTo(X[Bv], Y[Bv]); ctx.lineTo(X[Cv], Y[Cv]); ctx.closePath();
          ctx.fillStyle = col; ctx.fill();
          if (!opts.fast) { ctx.strokeStyle = col; ctx.lineWidth = 0.6; ctx.stroke(); }
          counts.mesh++;
        } else if (Lq.type === "lines") {
          C = Lq.col;
          ctx.beginPath();
          ctx.moveTo(X[2 * j], Y[2 * j]); ctx.lineTo(X[2 * j + 1], Y[2 * j + 1]);
          ctx.strokeStyle = "rgb(" + C[6 * j] + "," + C[6 * j + 1] + "," + C[6 * j + 2] + ")";
          ctx.lineWidth = lw; ctx.stroke();
          counts.lines++;
        } else {
          C = Lq.col;
          var sz2 = ps * (Lq.size || 1);
          ctx.fillStyle = "rgb(" + C[3 * j] + "," + C[3 * j + 1] + "," + C[3 * j + 2] + ")";
          ctx.fillRect(X[j] - sz2 / 2, Y[j] - sz2 / 2, sz2, sz2);
          counts.points++;
        }
      }
      return counts;
    };
    function totalVisible() {
      var t = 0;
      layers.forEach(function (L) { if (L.visible && L.type === "points") t += L.nprim; });
      return t;
    }
    this.painted = function () {
      var W = canvas.width, H = canvas.height;
      return paintedFraction(ctx.getImageData(0, 0, W, H).data, W, H);
    };
  }

  // --- the page ---------------------------------------------------------------------------------
  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    for (var k in attrs) if (Object.prototype.hasOwnProperty.call(attrs, k)) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function rgb(c) { return "rgb(" + c[0] + "," + c[1] + "," + c[2] + ")"; }

  function main() {
    var data = JSON.parse(document.getElementById("sixdtg-data").textContent);
    var opts = parseHash();
    var layers = data.layers || [];
    layers.forEach(prepare);
    var hide = (opts.hide || "").split(",").filter(Boolean), show = (opts.show || "").split(",").filter(Boolean);
    layers.forEach(function (L) {
      if (hide.indexOf(L.group) >= 0 || hide.indexOf(L.id) >= 0) L.visible = false;
      if (show.indexOf(L.group) >= 0 || show.indexOf(L.id) >= 0) L.visible = true;
    });

    var canvas = document.getElementById("view");
    var renderer = null, webgl = "off";
    if (opts.renderer !== "canvas") {
      try {
        renderer = new GLRenderer(canvas, layers);
        if (renderer.unavailable) { renderer = null; webgl = "unavailable"; } else webgl = "ok";
      } catch (exc) {
        webgl = "failed: " + exc.message;
        renderer = null;
        var fresh = canvas.cloneNode(false);  // a canvas that held a WebGL context cannot give a 2D one
        canvas.parentNode.replaceChild(fresh, canvas);
        canvas = fresh;
      }
    }
    if (!renderer) renderer = new CanvasRenderer(canvas, layers);
    body.setAttribute("data-renderer", renderer.name);
    body.setAttribute("data-webgl", webgl);
    body.setAttribute("data-layers", String(layers.length));
    var rn = document.getElementById("renderer");
    if (rn) rn.textContent = "renderer: " + (renderer.name === "webgl" ? "WebGL" : "canvas 2D (no WebGL)");

    var cam = new Camera(data);
    var state = { pointSize: Number(opts.pointsize || data.point_size || 2), dpr: window.devicePixelRatio || 1, fast: false };

    // layer toggles, grouped
    var panel = document.getElementById("layers");
    var groups = [];
    layers.forEach(function (L) { if (groups.indexOf(L.group) < 0) groups.push(L.group); });
    var boxes = {};
    groups.forEach(function (g) {
      var mine = layers.filter(function (L) { return L.group === g; });
      var fs = el("fieldset", { "class": "group", "data-group": g });
      var lg = el("legend");
      var gbox = el("input", { type: "checkbox", "data-group-toggle": g, id: "group-" + g });
      lg.appendChild(gbox);
      lg.appendChild(el("label", { "for": "group-" + g }, " " + g));
      fs.appendChild(lg);
      function syncGroup() {
        var on = mine.filter(function (L) { return L.visible; }).length;
        gbox.checked = on === mine.length;
        gbox.indeterminate = on > 0 && on < mine.length;
      }
      mine.forEach(function (L) {
        var row = el("div", { "class": "layer" });
        var box = el("input", { type: "checkbox", "data-layer": L.id, id: "layer-" + L.id });
        box.checked = L.visible;
        box.addEventListener("change", function () { L.visible = box.checked; syncGroup(); redraw(); });
        boxes[L.id] = box;
        row.appendChild(box);
        var lab = el("label", { "for": "layer-" + L.id });
        if (L.swatch || L.color) lab.appendChild(el("span", { "class": "swatch", style: "background:" + rgb(L.swatch || L.color) }));
        lab.appendChild(document.createTextNode(L.label || L.id));
        row.appendChild(lab);
        fs.appendChild(row);
      });
      gbox.addEventListener("change", function () {
        mine.forEach(function (L) { L.visible = gbox.checked; boxes[L.id].checked = gbox.checked; });
        syncGroup(); redraw();
      });
      syncGroup();
      panel.appendChild(fs);
    });

    var legend = document.getElementById("legend");
    (data.legend || []).forEach(function (it) {
      var row = el("div", { "class": "legend-item" });
      row.appendChild(el("span", { "class": "swatch", style: "background:" + rgb(it.color) }));
      row.appendChild(document.createTextNode(it.label));
      legend.appendChild(row);
    });

    function resize() {
      var r = canvas.getBoundingClientRect();
      var w = Math.max(64, Math.round(r.width * state.dpr)), h = Math.max(64, Math.round(r.height * state.dpr));
      if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    }
    var frames = 0;
    function frame() {
      resize();
      body.setAttribute("data-frames", String(++frames));
      var c = renderer.draw(cam, state);
      body.setAttribute("data-drawn-triangles", String(c.mesh));
      body.setAttribute("data-drawn-points", String(c.points));
      body.setAttribute("data-drawn-lines", String(c.lines));
    }
    var pending = false, idleTimer = null;
    function redraw(fast) {
      state.fast = !!fast && renderer.name === "canvas2d";
      if (pending) return;
      pending = true;
      var run = function () {
        if (!pending) return;
        pending = false;
        try { frame(); } catch (exc) { fail(exc && exc.stack ? exc.stack : exc); }
      };
      window.requestAnimationFrame(run);
      setTimeout(run, 120);  // where animation frames do not come (some headless set-ups)
      if (state.fast) {
        clearTimeout(idleTimer);
        idleTimer = setTimeout(function () { redraw(false); }, 180);
      }
    }

    // mouse and touch
    var drag = null;
    canvas.addEventListener("contextmenu", function (ev) { ev.preventDefault(); });
    canvas.addEventListener("mousedown", function (ev) {
      drag = { x: ev.clientX, y: ev.clientY, pan: ev.button === 2 || ev.button === 1 || ev.shiftKey };
      ev.preventDefault();
    });
    window.addEventListener("mouseup", function () { if (drag) { drag = null; redraw(false); } });
    window.addEventListener("mousemove", function (ev) {
      if (!drag) return;
      move(ev.clientX - drag.x, ev.clientY - drag.y, drag.pan);
      drag.x = ev.clientX; drag.y = ev.clientY;
    });
    function move(dx, dy, pan) {
      if (pan) {
        var B = cam.basis(), k = cam.dist * 2 * Math.tan(FOV / 2) / Math.max(1, canvas.clientHeight);
        cam.target = add(cam.target, add(scl(B.s, -dx * k), scl(B.u, dy * k)));
      } else {
        cam.yaw -= dx * 0.008;
        cam.pitch += dy * 0.008;
        cam.clampPitch();
      }
      redraw(true);
    }
    canvas.addEventListener("wheel", function (ev) {
      ev.preventDefault();
      cam.dist = Math.max(0.01, cam.dist * Math.exp(Math.max(-0.5, Math.min(0.5, ev.deltaY * 0.0015))));
      redraw(true);
    }, { passive: false });
    canvas.addEventListener("dblclick", function () { cam.home(); redraw(false); });
    var touch = null;
    canvas.addEventListener("touchstart", function (ev) {
      var t = ev.touches[0];
      touch = { x: t.clientX, y: t.clientY, n: ev.touches.length };
    }, { passive: true });
    canvas.addEventListener("touchmove", function (ev) {
      if (!touch) return;
      var t = ev.touches[0];
      move(t.clientX - touch.x, t.clientY - touch.y, ev.touches.length > 1);
      touch.x = t.clientX; touch.y = t.clientY;
      ev.preventDefault();
    }, { passive: false });
    canvas.addEventListener("touchend", function () { touch = null; redraw(false); });
    window.addEventListener("resize", function () { redraw(false); });
    var reset = document.getElementById("reset");
    if (reset) reset.addEventListener("click", function () { cam.home(); redraw(false); });
    var psize = document.getElementById("psize");
    if (psize) {
      psize.value = String(state.pointSize);
      psize.addEventListener("input", function () { state.pointSize = Number(psize.value); redraw(false); });
    }

    window.sixdtgViewer = { camera: cam, layers: layers, redraw: redraw, renderer: renderer.name };
    frame();  // the first frame synchronously, so "ready" means drawn
    body.setAttribute("data-painted", renderer.painted().toFixed(4));
    body.setAttribute("data-status", "ready");
  }

  try {
    main();
  } catch (exc) {
    body.setAttribute("data-status", "error");
    fail(exc && exc.stack ? exc.stack : exc);
  }
})();
