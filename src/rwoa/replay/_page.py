# ruff: noqa: E501  (the page script: JavaScript lines, not Python)
"""The replay page: HTML, CSS and the script that drives MeshCat's viewer.

:func:`rwoa.replay.html.replay_html` fills ``@TITLE@``, ``@MESHCAT@`` (the viewer bundle)
and ``@DATA@`` (the JSON record of the scene and runs).
"""

PAGE = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>@TITLE@</title>
<style>
  body { margin: 0; font: 13px system-ui, sans-serif; display: flex; height: 100vh;
         overflow: hidden; background: #f4f4f4; }
  #scene-wrap { position: relative; flex: 1 1 auto; min-width: 0; }
  #scene { width: 100%; height: 100vh; overflow: hidden; }
  #panel { flex: 0 0 440px; padding: 10px 12px; box-sizing: border-box; overflow-y: auto;
           border-left: 1px solid #ccc; background: #fff; }
  #panel h1 { font-size: 15px; margin: 0 0 8px 0; }
  .row { margin: 6px 0; display: flex; align-items: center; gap: 8px; flex-wrap: wrap; }
  #slider { flex: 1 1 auto; }
  #time { font-variant-numeric: tabular-nums; min-width: 80px; }
  #plot { border: 1px solid #ddd; cursor: crosshair; width: 416px; height: 250px; }
  #loading { position: absolute; left: 12px; bottom: 12px; background: #fff8; padding: 4px 8px; }
  table { border-collapse: collapse; } td { padding: 1px 6px; }
  .runs button.selected { background: #1060e0; color: #fff; }
</style>
</head>
<body>
<div id="scene-wrap"><div id="scene"></div><div id="loading">loading the scene...</div></div>
<div id="panel">
  <h1>@TITLE@</h1>
  <div class="row runs" id="runs"></div>
  <div class="row">
    <button id="play">Play</button>
    <label>speed <select id="speed">
      <option>0.1</option><option>0.25</option><option>0.5</option>
      <option selected>1</option><option>2</option></select></label>
    <span id="time">t = 0.000 s</span>
  </div>
  <div class="row"><input type="range" id="slider" min="0" max="1" step="0.001" value="0"></div>
  <div class="row">
    <label><input type="checkbox" id="show-margins" checked> margins</label>
    <label><input type="checkbox" id="show-path" checked> EE path</label>
    <label><input type="checkbox" id="show-critical" checked> critical point</label>
    <label><input type="checkbox" id="show-robot" checked> robot</label>
    <label><input type="checkbox" id="show-obstacles" checked> obstacles</label>
  </div>
  <canvas id="plot" width="416" height="250"></canvas>
  <div id="legend"></div>
  <table id="metrics"></table>
  <p style="color:#666">Clearance: signed distance between the robot's collision geometry and
  each obstacle's true shape (no margin). Critical point: the body point closest to an
  obstacle (C<sub>0</sub>, within d<sub>i</sub>) and the direction n<sub>0</sub> from the
  obstacle. Drag to orbit, scroll to zoom. The URL hash sets the state:
  <code>#t=1.5&amp;run=ds&amp;hide=robot</code>.</p>
</div>
<script>@MESHCAT@</script>
<script id="rwoa-data" type="application/json">@DATA@</script>
<script>
"use strict";
const DATA = JSON.parse(document.getElementById("rwoa-data").textContent);
const viewer = new MeshCat.Viewer(document.getElementById("scene"));
const COLORS = ["#d03020", "#2060d0", "#20a040", "#a040c0", "#e09000", "#008080"];
const state = { run: 0, time: 0, playing: false, speed: 1, last: null };
const runs = DATA.runs.map((run) => {
  const bytes = Uint8Array.from(atob(run.tracks), (c) => c.charCodeAt(0));
  const tracks = new Float32Array(bytes.buffer);
  return Object.assign({}, run, { tracks: tracks, paths: run.paths.map((p) => p.split("/")) });
});

async function gunzip(text) {
  const bytes = Uint8Array.from(atob(text), (c) => c.charCodeAt(0));
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

function frameAt(run, t) {
  let lo = 0, hi = run.t.length - 1;
  while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (run.t[mid] <= t) lo = mid; else hi = mid - 1; }
  return lo;
}

function duration() { const t = runs[state.run].t; return t[t.length - 1]; }

function visible(path, on) { viewer.set_property(path, "visible", on); }

function showFrame() {
  const run = runs[state.run];
  const k = frameAt(run, state.time);
  const count = run.paths.length;
  for (let i = 0; i < count; i++) {
    viewer.set_transform(run.paths[i], run.tracks.subarray((k * count + i) * 16, (k * count + i + 1) * 16));
  }
  document.getElementById("slider").value = state.time;
  document.getElementById("time").textContent = "t = " + state.time.toFixed(3) + " s";
  drawPlot();
  viewer.set_dirty();
}

function applyToggles() {
  const on = (id) => document.getElementById(id).checked;
  runs.forEach((run, i) => visible(["runs", String(i), "ee_path"], on("show-path") && i === state.run));
  visible(["ee"], on("show-path"));
  visible(["critical"], on("show-critical"));
  visible(["robot"], on("show-robot"));
  visible(["obstacles"], on("show-obstacles"));
  const count = runs[0].clearance.length;
  for (let k = 0; k < count && DATA.has_margins; k++) {
    visible(["obstacles", String(k), "margin"], on("show-margins"));
  }
  viewer.set_dirty();
}

function selectRun(index) {
  state.run = Math.max(0, Math.min(runs.length - 1, index));
  document.querySelectorAll("#runs button").forEach((b, i) => b.classList.toggle("selected", i === state.run));
  document.getElementById("slider").max = duration();
  state.time = Math.min(state.time, duration());
  fillMetrics();
  applyToggles();
  showFrame();
}

function fillMetrics() {
  const m = runs[state.run].metrics;
  const cell = (v) => v === null || v === undefined ? "-" : (typeof v === "number" ? v.toFixed(4) : (v === true ? "yes" : (v === false ? "no" : String(v))));
  const rows = [["collision", m.collision], ["min EE clearance [m]", m.min_ee_clearance_m],
    ["min body clearance [m]", m.min_body_clearance_m], ["reached", m.reached],
    ["time to target [s]", m.time_to_target_s]];
  document.getElementById("metrics").innerHTML = rows.map((r) => "<tr><td>" + r[0] + "</td><td>" + cell(r[1]) + "</td></tr>").join("");
}

function drawPlot() {
  const canvas = document.getElementById("plot");
  const g = canvas.getContext("2d");
  const run = runs[state.run];
  const W = canvas.width, H = canvas.height, left = 44, right = 8, top = 8, bottom = 24;
  const values = run.clearance.flat().filter((v) => v !== null);
  let low = Math.min(0, ...values) - 0.02;
  let high = Math.max(...values, DATA.influence_distance || 0) + 0.02;
  high = Math.min(high, Math.max(0.6, low + 0.2));
  const T = duration();
  const x = (t) => left + (W - left - right) * t / T;
  const y = (v) => top + (H - top - bottom) * (high - Math.max(low, Math.min(high, v))) / (high - low);
  g.clearRect(0, 0, W, H);
  g.font = "11px sans-serif"; g.fillStyle = "#333"; g.strokeStyle = "#bbb"; g.lineWidth = 1;
  g.strokeRect(left, top, W - left - right, H - top - bottom);
  const line = (v, color, dash, label) => {
    g.save(); g.strokeStyle = color; g.setLineDash(dash); g.beginPath();
    g.moveTo(left, y(v)); g.lineTo(W - right, y(v)); g.stroke(); g.restore();
    g.fillStyle = color; g.fillText(label, left + 4, y(v) - 3);
  };
  line(0, "#c00000", [], "0 (contact)");
  if (DATA.critical_distance !== null) line(DATA.critical_distance, "#e08000", [5, 4], "d_m");
  if (DATA.influence_distance !== null) line(DATA.influence_distance, "#808080", [5, 4], "d_i");
  g.fillStyle = "#333";
  for (let i = 0; i <= 4; i++) {
    const v = low + (high - low) * i / 4; g.fillText(v.toFixed(2), 2, y(v) + 4);
  }
  g.fillText("t [s]", (W + left) / 2 - 12, H - 8); g.fillText("0", left, H - 8); g.fillText(T.toFixed(1), W - right - 20, H - 8);
  run.clearance.forEach((series, k) => {
    g.strokeStyle = COLORS[k % COLORS.length]; g.lineWidth = 1.6; g.beginPath();
    let started = false;
    series.forEach((v, i) => {
      if (v === null) { started = false; return; }
      if (started) g.lineTo(x(run.t[i]), y(v)); else g.moveTo(x(run.t[i]), y(v));
      started = true;
    });
    g.stroke();
  });
  g.strokeStyle = "#000"; g.lineWidth = 1; g.beginPath();
  g.moveTo(x(state.time), top); g.lineTo(x(state.time), H - bottom); g.stroke();
  document.getElementById("legend").innerHTML = run.obstacle_names.map((n, k) =>
    "<span style='color:" + COLORS[k % COLORS.length] + "'>&#9632; " + n + "</span>").join(" &nbsp; ") + " &nbsp; clearance [m]";
}

function setPlaying(on) {
  state.playing = on; state.last = null;
  document.getElementById("play").textContent = on ? "Pause" : "Play";
  if (on && state.time >= duration()) state.time = 0;
}

function tick(now) {
  if (state.playing) {
    if (state.last !== null) {
      state.time += (now - state.last) / 1000 * state.speed;
      if (state.time >= duration()) { state.time = duration(); setPlaying(false); }
      showFrame();
    }
    state.last = now;
  }
  requestAnimationFrame(tick);
}

function readHash() {
  const params = new URLSearchParams(location.hash.replace(/^#/, ""));
  if (params.has("run")) {
    const wanted = params.get("run");
    const found = runs.findIndex((r) => r.name === wanted);
    selectRun(found >= 0 ? found : Number(wanted) || 0);
  }
  if (params.has("speed")) {
    state.speed = Number(params.get("speed")) || 1;
    document.getElementById("speed").value = String(state.speed);
  }
  const hidden = (params.get("hide") || "").split(",");
  for (const name of ["margins", "path", "critical", "robot", "obstacles"]) {
    document.getElementById("show-" + name).checked = !hidden.includes(name);
  }
  applyToggles();
  if (params.has("t")) {
    state.time = Math.max(0, Math.min(duration(), Number(params.get("t")) || 0));
    setPlaying(false);
  } else {
    setPlaying(params.get("play") !== "0");
  }
  showFrame();
}

function setCamera() {
  // MeshCat's camera rig: /Cameras/default is the orbit centre, the camera object under
  // "rotated" is in a y-up frame (world x, z, -y).
  const p = DATA.camera.position, c = DATA.camera.target;
  const d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
  viewer.set_transform(["Cameras", "default"], [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, c[0], c[1], c[2], 1]);
  viewer.set_property(["Cameras", "default", "rotated", "<object>"], "position", [d[0], d[2], -d[1]]);
}

async function main() {
  for (const command of DATA.commands) viewer.handle_command_bytearray(await gunzip(command));
  const buttons = document.getElementById("runs");
  if (runs.length > 1) {
    runs.forEach((run, i) => {
      const b = document.createElement("button"); b.textContent = run.name;
      b.onclick = () => selectRun(i); buttons.appendChild(b);
    });
  }
  setCamera();
  document.getElementById("play").onclick = () => setPlaying(!state.playing);
  document.getElementById("speed").onchange = (e) => { state.speed = Number(e.target.value); };
  document.getElementById("slider").oninput = (e) => { setPlaying(false); state.time = Number(e.target.value); showFrame(); };
  document.querySelectorAll("input[type=checkbox]").forEach((box) => { box.onchange = applyToggles; });
  document.getElementById("plot").onclick = (e) => {
    const rect = e.target.getBoundingClientRect();
    const fraction = (e.clientX - rect.left - 44 * rect.width / 416) / (rect.width * (416 - 52) / 416);
    setPlaying(false); state.time = Math.max(0, Math.min(duration(), fraction * duration())); showFrame();
  };
  window.addEventListener("hashchange", readHash);
  selectRun(0);
  readHash();
  viewer.render();
  document.getElementById("loading").remove();
  document.body.dataset.ready = "1";
  requestAnimationFrame(tick);
}
main().catch((error) => { document.getElementById("loading").textContent = "replay failed: " + error; throw error; });
</script>
</body>
</html>
"""
