// The ncasense dashboard: draws the snapshots the server pushes over /ws and sends the
// buttons' commands back. Board frame of SPEC section 1: origin at the board's centre, mm, +y up.
"use strict";

const $ = (id) => document.getElementById(id);
const WINDOW_S = 60;
const TRAIL_S = 3;
let hello = null;
let latest = null;
let drawn = true;
let nextId = 1;
const history = []; // {t, x, y, err}
// The page's latency: drawing time minus the time the session handed the frame over, ms, for
// the last LATENCY_SAMPLES frames drawn (a ring).
const LATENCY_SAMPLES = 2000;
const latency = [];
let latencyNext = 0;
let measuredFrames = -1;
let latencyShown = 0;

function socketUrl() {
  const token = new URLSearchParams(location.search).get("token");
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  return scheme + "//" + location.host + "/ws" + (token ? "?token=" + encodeURIComponent(token) : "");
}

let ws = null;
function connect() {
  ws = new WebSocket(socketUrl());
  ws.onopen = () => { $("status").textContent = "connected to the server"; };
  ws.onclose = () => {
    $("status").textContent = "server gone: reconnecting";
    setTimeout(connect, 1000);
  };
  ws.onmessage = (event) => {
    const msg = JSON.parse(event.data);
    if (msg.type === "hello") onHello(msg);
    else if (msg.type === "snapshot") onSnapshot(msg);
    else if (msg.type === "reply") notice(msg.message, !msg.ok);
  };
}

function send(obj) {
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(obj));
}

function command(action, extra) {
  send({ type: "command", id: nextId++, command: Object.assign({ action }, extra || {}) });
}

function notice(text, isError) {
  const n = $("notice");
  n.textContent = text;
  n.className = isError ? "error" : "";
}

function onHello(msg) {
  hello = msg;
  $("source").textContent = msg.source + " | model: " + msg.model;
  $("unit").textContent = msg.unit;
  $("controls").hidden = !msg.control;
  $("replay").hidden = !msg.replay;
}

function onSnapshot(msg) {
  latest = msg;
  const f = msg.frame;
  if (f) {
    const last = history[history.length - 1];
    if (last && msg.t_s < last.t) history.length = 0; // the server restarted
    let err = null;
    if (msg.truth) err = Math.hypot(f.mean[0] - msg.truth[0], f.mean[1] - msg.truth[1]);
    if (!last || msg.t_s > last.t) history.push({ t: msg.t_s, x: f.mean[0], y: f.mean[1], err });
    while (history.length && history[0].t < msg.t_s - WINDOW_S) history.shift();
  }
  updatePanel(msg);
  if (drawn) {
    drawn = false;
    // Draw at the screen's pace; ask for the next snapshot once drawn (a hidden tab, whose
    // animation frames stop, asks once a second).
    const timer = setTimeout(frameDone, 1000);
    requestAnimationFrame(() => { clearTimeout(timer); frameDone(); });
  }
}

function frameDone() {
  if (drawn) return;
  drawBoard();
  drawPlot();
  measureLatency();
  drawn = true;
  send({ type: "ready" });
}

// Wall-clock now, ms since the Unix epoch (sub-millisecond where the browser allows).
function wallMs() {
  return performance.timeOrigin + performance.now();
}

function measureLatency() {
  if (!latest || !latest.frame || typeof latest.decoded_unix_ms !== "number" || latest.frames === measuredFrames) return;
  measuredFrames = latest.frames;
  const ms = wallMs() - latest.decoded_unix_ms;
  if (latency.length < LATENCY_SAMPLES) latency.push(ms); else latency[latencyNext] = ms;
  latencyNext = (latencyNext + 1) % LATENCY_SAMPLES;
  // The figures at most twice a second (sorting is the page's cost, not the server's).
  const now = performance.now();
  if (now - latencyShown < 500 && latency.length > 1) return;
  latencyShown = now;
  const sorted = latency.slice().sort((a, b) => a - b);
  const rank = (p) => sorted[Math.min(sorted.length - 1, Math.max(0, Math.ceil(p * sorted.length) - 1))];
  $("latency-median").textContent = fmt(rank(0.5), 2);
  $("latency-p99").textContent = fmt(rank(0.99), 2);
  $("latency-n").textContent = sorted.length;
}

function fmt(v, digits) {
  return v === null || v === undefined || !isFinite(v) ? "-" : v.toFixed(digits);
}

function spread(f) {
  if (!f.estimates.length) return 0;
  let s = 0;
  for (const e of f.estimates) s += (e[0] - f.mean[0]) ** 2 + (e[1] - f.mean[1]) ** 2;
  return Math.sqrt(s / f.estimates.length);
}

function updatePanel(msg) {
  const f = msg.frame;
  const s = msg.stats;
  $("status").textContent = msg.status;
  $("frames").textContent = msg.frames;
  $("dropped").textContent = s.dropped;
  $("crc").textContent = s.crc_errors;
  $("malformed").textContent = s.malformed;
  $("resyncs").textContent = s.resyncs;
  $("flagged").textContent = s.flagged;
  if (f) {
    $("fps").textContent = fmt(f.fps, 1);
    $("seq").textContent = f.seq;
    $("phase").textContent = f.phase === "baseline" ? "taking the baseline (keep the board empty)" : "live";
    $("mean-x").textContent = fmt(f.mean[0], 2);
    $("mean-y").textContent = fmt(f.mean[1], 2);
    $("spread").textContent = fmt(spread(f), 2);
  }
  if (msg.truth) {
    $("truth").textContent = "(" + fmt(msg.truth[0], 1) + ", " + fmt(msg.truth[1], 1) + ")";
    if (f) $("error").textContent = fmt(Math.hypot(f.mean[0] - msg.truth[0], f.mean[1] - msg.truth[1]), 2);
    $("error-key").hidden = false;
  }
  const r = msg.recording;
  $("recording").textContent = r
    ? "recording: " + r.frames + " frames" + (r.dataset_samples !== null ? ", " + r.dataset_samples + " data-set samples" : "") + " in " + r.dir
    : "not recording";
  if (msg.replay) $("pause").textContent = msg.replay.paused ? "Play" : "Pause";
}

function fitCanvas(canvas) {
  const ratio = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(canvas.clientWidth * ratio));
  const h = Math.max(1, Math.round(canvas.clientHeight * ratio));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  return canvas.getContext("2d");
}

// Dark blue -> red -> yellow, t in 0..1.
function heat(t) {
  t = Math.min(1, Math.max(0, t));
  const r = Math.round(255 * Math.min(1, 2 * t));
  const g = Math.round(255 * Math.max(0, 2 * t - 1));
  const b = Math.round(120 * (1 - t));
  return "rgb(" + r + "," + g + "," + b + ")";
}

function drawColourBar(lo, hi) {
  const c = $("colourbar");
  const ctx = c.getContext("2d");
  for (let x = 0; x < c.width; x++) { ctx.fillStyle = heat(x / (c.width - 1)); ctx.fillRect(x, 0, 1, c.height); }
  $("bar-min").textContent = fmt(lo, 1);
  $("bar-max").textContent = fmt(hi, 1);
}

function drawBoard() {
  if (!hello) return;
  const canvas = $("board");
  const ctx = fitCanvas(canvas);
  const b = hello.board;
  const W = b.cols * b.pitch_mm, H = b.rows * b.pitch_mm;
  const margin = 24 * (window.devicePixelRatio || 1);
  // Half a coil pitch around the board stays in view: estimates just off the board are drawn.
  const reach = b.pitch_mm / 2;
  const scale = Math.min((canvas.width - 2 * margin) / (W + 2 * reach), (canvas.height - 2 * margin) / (H + 2 * reach));
  const cx = canvas.width / 2, cy = canvas.height / 2;
  const px = (x) => cx + x * scale;
  const py = (y) => cy - y * scale; // +y up
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.fillStyle = "#2f3b2f";
  ctx.fillRect(px(-W / 2), py(H / 2), W * scale, H * scale);
  const f = latest && latest.frame;
  const readings = f && f.readings;
  let lo = 0, hi = 1;
  if (readings) {
    lo = Math.min(0, ...readings);
    hi = Math.max(...readings);
    if (!(hi > lo)) hi = lo + 1;
  }
  drawColourBar(lo, hi);
  for (let i = 0; i < b.rows; i++) {
    for (let j = 0; j < b.cols; j++) {
      const x = -W / 2 + (j + 0.5) * b.pitch_mm, y = -H / 2 + (i + 0.5) * b.pitch_mm;
      const k = i * b.cols + j;
      ctx.fillStyle = readings ? heat((readings[k] - lo) / (hi - lo)) : "#777";
      ctx.fillRect(px(x - b.coil_mm / 2), py(y + b.coil_mm / 2), b.coil_mm * scale, b.coil_mm * scale);
      if (f && f.flags[k]) {
        ctx.strokeStyle = "#ff0"; ctx.lineWidth = 2;
        ctx.strokeRect(px(x - b.coil_mm / 2), py(y + b.coil_mm / 2), b.coil_mm * scale, b.coil_mm * scale);
      }
    }
  }
  // Axes through the origin, with their mm marks.
  ctx.strokeStyle = "rgba(255,255,255,0.35)"; ctx.lineWidth = 1;
  ctx.beginPath(); ctx.moveTo(px(-W / 2), py(0)); ctx.lineTo(px(W / 2), py(0));
  ctx.moveTo(px(0), py(-H / 2)); ctx.lineTo(px(0), py(H / 2)); ctx.stroke();
  ctx.fillStyle = "#222"; ctx.font = 11 * (window.devicePixelRatio || 1) + "px sans-serif";
  ctx.fillText("+x " + (W / 2) + " mm", px(W / 2) - 60 * (window.devicePixelRatio || 1), py(-H / 2) + 16 * (window.devicePixelRatio || 1));
  ctx.fillText("+y " + (H / 2) + " mm", px(-W / 2), py(H / 2) - 6);
  if (!f) return;
  const dot = (x, y, r, fill, stroke) => {
    ctx.beginPath(); ctx.arc(px(x), py(y), r, 0, 2 * Math.PI);
    if (fill) { ctx.fillStyle = fill; ctx.fill(); }
    if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = 1.5; ctx.stroke(); }
  };
  const unit = Math.max(2, 0.9 * scale);
  for (const e of f.estimates) dot(e[0], e[1], 2.2 * unit, "#fff", "#000");
  const now = latest.t_s;
  for (const h of history) {
    const age = now - h.t;
    if (age <= TRAIL_S) dot(h.x, h.y, 2.5 * unit, "rgba(224,25,125," + (0.6 * (1 - age / TRAIL_S)).toFixed(3) + ")");
  }
  const s = spread(f);
  ctx.setLineDash([6, 4]);
  ctx.beginPath(); ctx.arc(px(f.mean[0]), py(f.mean[1]), Math.max(1, s * scale), 0, 2 * Math.PI);
  ctx.strokeStyle = "#e0197d"; ctx.lineWidth = 2; ctx.stroke();
  ctx.setLineDash([]);
  dot(f.mean[0], f.mean[1], 4 * unit, "#e0197d", "#fff");
  if (latest.truth) {
    const [tx, ty] = latest.truth;
    ctx.strokeStyle = "#00a651"; ctx.lineWidth = 3;
    ctx.beginPath(); ctx.moveTo(px(tx) - 8, py(ty)); ctx.lineTo(px(tx) + 8, py(ty));
    ctx.moveTo(px(tx), py(ty) - 8); ctx.lineTo(px(tx), py(ty) + 8); ctx.stroke();
  }
}

function drawPlot() {
  const canvas = $("plot");
  const ctx = fitCanvas(canvas);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (!hello || !history.length) return;
  const b = hello.board;
  const lim = Math.max(b.cols, b.rows) * b.pitch_mm / 2;
  const ratio = window.devicePixelRatio || 1;
  const left = 36 * ratio, bottom = 16 * ratio;
  const w = canvas.width - left, h = canvas.height - bottom;
  const t1 = history[history.length - 1].t, t0 = t1 - WINDOW_S;
  const X = (t) => left + ((t - t0) / WINDOW_S) * w;
  const Y = (v) => h / 2 - (v / lim) * (h / 2 - 4);
  ctx.strokeStyle = "#ccc"; ctx.lineWidth = 1;
  ctx.beginPath(); ctx.moveTo(left, Y(0)); ctx.lineTo(canvas.width, Y(0)); ctx.stroke();
  ctx.fillStyle = "#444"; ctx.font = 10 * ratio + "px sans-serif";
  ctx.fillText("+" + lim, 2, Y(lim) + 10 * ratio);
  ctx.fillText("0", 2, Y(0) + 4);
  ctx.fillText("-" + lim, 2, Y(-lim));
  ctx.fillText("-60 s", left, canvas.height - 3);
  ctx.fillText("now", canvas.width - 26 * ratio, canvas.height - 3);
  const line = (key, colour) => {
    ctx.strokeStyle = colour; ctx.lineWidth = 1.5 * ratio; ctx.beginPath();
    let started = false;
    for (const p of history) {
      if (p[key] === null) continue;
      if (started) ctx.lineTo(X(p.t), Y(p[key])); else { ctx.moveTo(X(p.t), Y(p[key])); started = true; }
    }
    ctx.stroke();
  };
  line("x", "#d62728");
  line("y", "#1f77b4");
  if (latest && latest.truth) line("err", "#000");
}

$("rebaseline").onclick = () => command("rebaseline");
$("restart").onclick = () => command("restart_agents");
$("rec-start").onclick = () => {
  const object = $("rec-object").value.trim();
  if (!object) { command("start_recording"); return; }
  const x = parseFloat($("rec-x").value), y = parseFloat($("rec-y").value);
  if (!isFinite(x) || !isFinite(y)) { notice("a labelled recording needs the object's x and y in mm", true); return; }
  command("start_recording", { object, x_mm: x, y_mm: y });
};
$("rec-stop").onclick = () => command("stop_recording");
$("pause").onclick = () => command(latest && latest.replay && latest.replay.paused ? "resume" : "pause");
$("speed").onchange = () => command("speed", { value: parseFloat($("speed").value) });
window.addEventListener("resize", () => { drawBoard(); drawPlot(); });
connect();
