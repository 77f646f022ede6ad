// sonofem live: the page's side. Sends control messages, draws the frames the server
// streams (binary: 4-byte little-endian header length, JSON header, uint8 grey pixels).
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const canvas = $("image");
  const ctx = canvas.getContext("2d");
  const off = document.createElement("canvas");
  const offCtx = off.getContext("2d");
  const M = { left: 62, top: 34, right: 96, bottom: 46 };  // margins of the image, px

  // what tests and benchmarks read (window.sonofemLive)
  const live = {
    frames: 0, latencies: [], coalesced: 0, meta: null, pixels: null, drawnAt: [],
    errors: [], ready: false, client: null, limits: null, lastMessage: null,
    timings: [],  // per frame: the server's timings_ms, server_ms and the page's draw_ms
  };
  window.sonofemLive = live;

  let ws = null;
  let nextId = 1;
  const pending = new Map();  // input id -> performance.now() when sent
  let layout = null;          // {x0, y0, w, h, scale}
  let dragging = null;
  let limits = null;
  let target = { slide_mm: 0, depth_mm: 0 };
  let viewDepth = Infinity;   // depth of view, mm (Infinity: the whole zone)

  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    ws = new WebSocket(`${proto}//${location.host}/ws${location.search}`);
    ws.binaryType = "arraybuffer";
    ws.onmessage = (ev) => {
      if (typeof ev.data === "string") onJson(JSON.parse(ev.data));
      else onFrame(ev.data);
    };
    ws.onclose = () => {
      live.ready = false;
      const error = lastPhase && lastPhase.state === "error";
      showPhase({ state: "closed", message: error ? `error: ${lastPhase.message}\n(the server ` +
        "stopped)" : "the server closed the connection (stopped?)" });
    };
  }

  function send(msg) {
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg));
  }

  function sendPose(change) {
    const id = nextId++;
    pending.set(id, performance.now());
    send(Object.assign({ type: "pose", id: id }, change));
  }
  live._sendPose = sendPose;  // what drag, wheel, keys and sliders call (benchmarks too)

  let lastPhase = null;

  function showPhase(phase) {
    if (phase.state !== "closed") lastPhase = phase;
    const el = $("phase");
    el.classList.toggle("error", phase.state === "error" || phase.state === "closed");
    if (phase.state === "ready") { el.classList.add("hidden"); return; }
    el.classList.remove("hidden");
    let text = phase.message || phase.state;
    if (phase.state === "precomputing") {
      text = `${phase.message}\nelapsed ${phase.elapsed_s.toFixed(1)} s`;
      if (phase.estimate_s) text += ` of about ${phase.estimate_s.toFixed(0)} s`;
    } else if (phase.state === "error") {
      text = `error: ${phase.message}`;
    }
    el.textContent = text;
  }

  function onJson(msg) {
    live.lastMessage = msg;
    if (msg.type === "hello") {
      live.client = msg.client || live.client;
      showPhase(msg.phase);
      if (msg.limits) setLimits(msg);
      target = msg.target || target;
    } else if (msg.type === "phase") {
      showPhase(msg.phase);
    } else if (msg.type === "frozen") {
      $("freeze").classList.toggle("on", msg.on);
      $("freeze").textContent = msg.on ? "unfreeze" : "freeze";
    } else if (msg.type === "recording") {
      $("record").classList.toggle("on", msg.on);
      $("record").textContent = msg.on ? "stop recording" : "record";
      if (msg.on) $("message").textContent = "recording: press deeper to record a compression";
    } else if (msg.type === "recorded") {
      $("message").textContent = msg.error ? `not recorded: ${msg.error}` :
        `recorded ${msg.frames} of ${msg.recorded} frames:\n${msg.paths.join("\n")}`;
    } else if (msg.type === "saved") {
      $("message").textContent = msg.error ? `save failed: ${msg.error}` :
        `saved ${msg.paths.join("\n")}`;
    }
  }

  function setLimits(msg) {
    limits = msg.limits;
    live.limits = limits;
    live.ready = true;
    const d = $("depth-slider");
    d.max = limits.max_depth_mm;
    d.step = 0.05;
    const s = $("slide-slider");
    s.min = limits.slide_mm[0];
    s.max = limits.slide_mm[1];
    s.step = limits.step_mm || 1;
    for (const k of ["rock", "fan", "turn"]) $(`${k}-note`).textContent = limits.unsupported[k];
    $("gain").value = msg.gain_db;
    $("gain-value").textContent = msg.gain_db;
    $("dr").value = msg.dynamic_range_db;
    $("dr-value").textContent = msg.dynamic_range_db;
  }

  function setViewRange(meta) {
    const v = $("view");
    const deepest = meta.axial_mm[1];
    if (Number(v.max) !== Math.round(deepest * 10) / 10) {
      v.min = Math.min(2, deepest);
      v.max = Math.round(deepest * 10) / 10;
      v.value = v.max;
    }
  }

  function onFrame(buffer) {
    const n = new DataView(buffer).getUint32(0, true);
    const meta = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, n)));
    const pixels = new Uint8Array(buffer, 4 + n);
    setViewRange(meta);
    const t0 = performance.now();
    draw(meta, pixels);
    const now = performance.now();
    live.timings.push(Object.assign({ server_ms: meta.server_ms, draw_ms: now - t0 },
      meta.timings_ms));
    if (live.timings.length > 2000) live.timings.shift();
    live.frames += 1;
    live.meta = meta;
    live.pixels = pixels;
    live.drawnAt.push(now);
    if (live.drawnAt.length > 240) live.drawnAt.shift();
    target = { slide_mm: meta.slide_mm, depth_mm: meta.depth_mm };
    const ack = meta.ack == null ? null : Number(meta.ack);
    if (ack != null && pending.has(ack)) {
      const ms = now - pending.get(ack);
      live.latencies.push(ms);
      $("latency").textContent = ms.toFixed(0);
      for (const id of Array.from(pending.keys())) {
        if (id < ack) live.coalesced += 1;
        if (id <= ack) pending.delete(id);
      }
    }
    readouts(meta);
    topView(meta);
  }

  // top view (x right, z down): the block, the path's footprint centres, the probe
  function topView(meta) {
    if (!limits || !limits.block_xz_mm) return;
    const c = $("map"), g = c.getContext("2d"), pad = 4;
    const [bx, bz] = limits.block_xz_mm;
    const top = 28;  // room for the caption
    const s = Math.min((c.width - 2 * pad) / bx, (c.height - top - pad) / bz);
    const X = (x) => pad + x * s, Z = (z) => top + z * s;
    g.clearRect(0, 0, c.width, c.height);
    g.strokeStyle = "#888"; g.strokeRect(X(0), Z(0), bx * s, bz * s);
    g.fillStyle = "#888"; g.font = "10px system-ui, sans-serif";
    g.fillText("top view", pad, 10);
    g.fillText(`${bx} x ${bz} mm`, pad, 22);
    const path = limits.path_xz_mm;
    g.strokeStyle = "#5fa8d3"; g.beginPath();
    g.moveTo(X(path[0][0]), Z(path[0][1]));
    g.lineTo(X(path[path.length - 1][0]), Z(path[path.length - 1][1])); g.stroke();
    const [w, e] = limits.zone_mm, [lx, lz] = limits.lateral_xz, [cx, cz] = meta.centre_xz_mm;
    g.save(); g.translate(X(cx), Z(cz)); g.rotate(Math.atan2(lz, lx));
    g.fillStyle = "rgba(255, 210, 127, 0.85)"; g.fillRect(-w * s / 2, -e * s / 2, w * s, Math.max(e * s, 2));
    g.restore();
  }

  function readouts(meta) {
    $("force").textContent = meta.force_n.toFixed(3);
    $("depth").textContent = meta.depth_mm.toFixed(2);
    $("slide").textContent = (meta.slide_mm >= 0 ? "+" : "") + meta.slide_mm.toFixed(2);
    $("centre").textContent = meta.centre_xz_mm.map((v) => v.toFixed(2)).join(", ");
    $("turn").textContent = meta.turn_deg.toFixed(1);
    $("sfps").textContent = meta.fps.toFixed(0);
    const t = live.drawnAt;
    let fps = 0;
    if (t.length > 1) {
      const since = t.filter((x) => x > t[t.length - 1] - 1000);
      fps = since.length > 1 ? (since.length - 1) * 1000 / (since[since.length - 1] - since[0]) : 0;
    }
    $("fps").textContent = fps.toFixed(0);
    const p = meta.timings_ms;
    $("parts").textContent = `frame ${p.frame.toFixed(1)} (deformation ${(p.deformation || 0).toFixed(1)}, ` +
      `scatterers ${(p.scatterers || 0).toFixed(1)}, B-mode ${(p.bmode || 0).toFixed(1)}) ms`;
    $("depth-slider").value = meta.depth_mm;
    $("slide-slider").value = meta.slide_mm;
  }

  function draw(meta, pixels) {
    const w = meta.width, h = meta.height;
    if (off.width !== w || off.height !== h) { off.width = w; off.height = h; }
    const img = offCtx.createImageData(w, h);
    const rgba = img.data;
    for (let i = 0, j = 0; i < pixels.length; i++, j += 4) {
      const v = pixels[i];
      rgba[j] = v; rgba[j + 1] = v; rgba[j + 2] = v; rgba[j + 3] = 255;
    }
    offCtx.putImageData(img, 0, 0);
    // pixel centres span lateral_mm / axial_mm: the image spans half a pixel more
    const dx = (meta.lateral_mm[1] - meta.lateral_mm[0]) / Math.max(w - 1, 1);
    const dz = (meta.axial_mm[1] - meta.axial_mm[0]) / Math.max(h - 1, 1);
    const lat = [meta.lateral_mm[0] - dx / 2, meta.lateral_mm[1] + dx / 2];
    const full = [meta.axial_mm[0] - dz / 2, meta.axial_mm[1] + dz / 2];
    // depth of view: the image is shown down to viewDepth (mm) only
    const rows = Math.max(1, Math.min(h, Math.round((viewDepth - full[0]) / dz)));
    const ax = [full[0], full[0] + rows * dz];
    $("view-value").textContent = ax[1].toFixed(1);
    const availW = canvas.width - M.left - M.right, availH = canvas.height - M.top - M.bottom;
    const scale = Math.min(availW / (lat[1] - lat[0]), availH / (ax[1] - ax[0]));
    const W = scale * (lat[1] - lat[0]), H = scale * (ax[1] - ax[0]);
    layout = { x0: M.left, y0: M.top, w: W, h: H, scale: scale, lat: lat, ax: ax };
    ctx.fillStyle = "#111";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    ctx.imageSmoothingEnabled = true;
    ctx.drawImage(off, 0, 0, w, rows, M.left, M.top, W, H);
    axes(layout);
    dbBar(layout, meta);
  }

  function ticks(lo, hi) {
    const span = hi - lo;
    const step = span > 30 ? 10 : span > 12 ? 5 : span > 5 ? 2 : 1;
    const out = [];
    for (let v = Math.ceil(lo / step - 1e-3) * step; v <= hi + 1e-9; v += step) out.push(v);
    return out;
  }

  function axes(L) {
    ctx.strokeStyle = "#aaa"; ctx.fillStyle = "#ccc"; ctx.lineWidth = 1;
    ctx.font = "12px system-ui, sans-serif";
    ctx.strokeRect(L.x0 - 0.5, L.y0 - 0.5, L.w + 1, L.h + 1);
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (const v of ticks(L.lat[0], L.lat[1])) {
      const x = L.x0 + (v - L.lat[0]) * L.scale;
      ctx.beginPath(); ctx.moveTo(x, L.y0 + L.h); ctx.lineTo(x, L.y0 + L.h + 5); ctx.stroke();
      ctx.fillText(String(Math.round(v * 10) / 10), x, L.y0 + L.h + 7);
    }
    ctx.fillText("lateral (mm)", L.x0 + L.w / 2, L.y0 + L.h + 24);
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (const v of ticks(L.ax[0], L.ax[1])) {
      const y = L.y0 + (v - L.ax[0]) * L.scale;
      ctx.beginPath(); ctx.moveTo(L.x0 - 5, y); ctx.lineTo(L.x0, y); ctx.stroke();
      ctx.fillText(String(Math.round(v * 10) / 10), L.x0 - 8, y);
    }
    ctx.save();
    ctx.translate(16, L.y0 + L.h / 2); ctx.rotate(-Math.PI / 2);
    ctx.textAlign = "center"; ctx.fillText("depth (mm)", 0, 0);
    ctx.restore();
    // the probe face
    ctx.fillStyle = "#5fa8d3";
    ctx.fillRect(L.x0, L.y0 - 8, L.w, 6);
  }

  function dbBar(L, meta) {
    const x = L.x0 + L.w + 18, w = 14, top = L.y0, h = Math.min(L.h, 300);
    const grad = ctx.createLinearGradient(0, top, 0, top + h);
    grad.addColorStop(0, "#fff"); grad.addColorStop(1, "#000");
    ctx.fillStyle = grad; ctx.fillRect(x, top, w, h);
    ctx.strokeStyle = "#aaa"; ctx.strokeRect(x - 0.5, top - 0.5, w + 1, h + 1);
    ctx.fillStyle = "#ccc"; ctx.textAlign = "left"; ctx.textBaseline = "middle";
    // grey level v shows image dB = (v - 1) dr - gain: white -gain, black -gain - dr
    const dr = meta.dynamic_range_db, g = meta.gain_db, hi = -g, lo = -g - dr;
    const every = dr > 40 ? 10 : 5;
    for (let db = Math.floor(hi / every) * every; db >= lo - 1e-9; db -= every) {
      const y = top + h * (hi - db) / dr;
      ctx.beginPath(); ctx.moveTo(x + w, y); ctx.lineTo(x + w + 4, y); ctx.stroke();
      ctx.fillText(db.toFixed(0), x + w + 6, y);
    }
    ctx.fillText("dB", x, top + h + 14);
  }

  // -- input ----------------------------------------------------------------------
  function step() { return (limits && limits.step_mm) || 0.5; }

  document.addEventListener("keydown", (ev) => {
    if (ev.target && ev.target.tagName === "INPUT" && ev.target.type === "range") return;
    let change = null;
    switch (ev.key) {
      case "ArrowLeft": change = { dslide_mm: -step() }; break;
      case "ArrowRight": change = { dslide_mm: step() }; break;
      case "ArrowDown": case "s": case "S": change = { ddepth_mm: 0.1 }; break;
      case "ArrowUp": case "w": case "W": change = { ddepth_mm: -0.1 }; break;
      case "f": case "F": send({ type: "freeze" }); break;
      case "p": case "P": send({ type: "save" }); break;
      case "r": case "R": send({ type: "record" }); break;
      default: return;
    }
    ev.preventDefault();
    if (change) sendPose(change);
  });

  canvas.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const mm = Math.max(-0.5, Math.min(0.5, ev.deltaY * 0.001));
    sendPose({ ddepth_mm: mm });
  }, { passive: false });

  canvas.addEventListener("mousedown", (ev) => {
    dragging = { x: ev.clientX, slide: target.slide_mm, sent: target.slide_mm };
    canvas.focus();
  });
  window.addEventListener("mouseup", () => { dragging = null; });
  window.addEventListener("mousemove", (ev) => {
    if (!dragging || !layout) return;
    // dragging right moves the probe right (+ lateral): the tissue moves left in the image
    const want = dragging.slide + (ev.clientX - dragging.x) / layout.scale;
    const snapped = Math.round(want / step()) * step();
    if (Math.abs(snapped - dragging.sent) > 1e-9) {
      dragging.sent = snapped;
      sendPose({ slide_mm: snapped });
    }
  });

  $("depth-slider").addEventListener("input", (ev) => sendPose({ depth_mm: Number(ev.target.value) }));
  $("slide-slider").addEventListener("input", (ev) => sendPose({ slide_mm: Number(ev.target.value) }));
  function display() {
    $("gain-value").textContent = $("gain").value;
    $("dr-value").textContent = $("dr").value;
    send({ type: "display", gain_db: Number($("gain").value), dynamic_range_db: Number($("dr").value) });
  }
  $("view").addEventListener("input", (ev) => {
    viewDepth = Number(ev.target.value) >= Number(ev.target.max) ? Infinity : Number(ev.target.value);
    if (live.meta) draw(live.meta, live.pixels);
  });
  $("gain").addEventListener("input", display);
  $("dr").addEventListener("input", display);
  $("freeze").addEventListener("click", () => send({ type: "freeze" }));
  $("save").addEventListener("click", () => send({ type: "save" }));
  $("record").addEventListener("click", () => send({ type: "record" }));

  connect();
  canvas.focus();
})();
