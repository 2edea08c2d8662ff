// fieldnav console: the live view, the field map, robot panels and plots, controls.
// Plain JS, no libraries: the page works offline from the package's files.
"use strict";

const PLOT_WINDOW_S = 30;        // the plots show the last 30 s
const TRAIL_WINDOW_S = 30;
const RECONNECT_MS = 1000;
const $ = (id) => document.getElementById(id);

const app = {
  socket: null, state: null, info: null, viewPaused: false, cam: null,
  history: {},            // robot id -> {t: [], series name -> []}
  trails: {},             // robot id -> [[t, x, y]]
  liveUrl: null, previewUrl: null, frames: 0,
};

// ---------------------------------------------------------------- helpers
async function post(path, body) {
  const response = await fetch(path, {method: "POST", headers: {"Content-Type": "application/json"},
                                      body: JSON.stringify(body || {})});
  let data = {};
  try { data = await response.json(); } catch (e) { data = {ok: false, reason: `HTTP ${response.status}`}; }
  return data;
}

function show(element, ok, text) {
  element.textContent = text;
  element.className = "answer " + (ok ? "ok" : "bad");
}

function fmt(value, digits = 0) {
  return (value === null || value === undefined || Number.isNaN(value)) ? "–" : Number(value).toFixed(digits);
}

const deg = (rad) => (rad === null || rad === undefined) ? null : rad * 180 / Math.PI;

// ---------------------------------------------------------------- the stream
function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const socket = new WebSocket(`${scheme}://${location.host}/ws`);
  socket.binaryType = "arraybuffer";
  app.socket = socket;
  socket.onopen = () => {
    setConn(true, "bus: connected");
    if (app.cam) socket.send(JSON.stringify({cam: app.cam}));
  };
  socket.onclose = () => {
    setConn(false, "disconnected, reconnecting…");
    setTimeout(connect, RECONNECT_MS);
  };
  socket.onerror = () => {};   // onclose follows and reconnects
  socket.onmessage = (event) => {
    if (typeof event.data === "string") onState(JSON.parse(event.data));
    else onBinary(new Uint8Array(event.data));
  };
}

function setConn(ok, text) {
  const badge = $("conn");
  badge.textContent = text;
  badge.className = "badge " + (ok ? "ok" : "bad");
}

function onBinary(bytes) {
  const kind = String.fromCharCode(bytes[0]);
  const newline = bytes.indexOf(10);
  const cam = new TextDecoder().decode(bytes.subarray(1, newline));
  const blob = new Blob([bytes.subarray(newline + 1)], {type: "image/jpeg"});
  const url = URL.createObjectURL(blob);
  if (kind === "F") {
    if (app.viewPaused || (app.cam && cam !== app.cam)) { URL.revokeObjectURL(url); return; }
    if (app.liveUrl) URL.revokeObjectURL(app.liveUrl);
    app.liveUrl = url;
    $("live").src = url;
    $("live").dataset.frames = String(++app.frames);
  } else if (kind === "S") {
    if (app.previewUrl) URL.revokeObjectURL(app.previewUrl);
    app.previewUrl = url;
    $("seg-preview").src = url;
  } else {
    URL.revokeObjectURL(url);
  }
}

function onState(state) {
  app.state = state;
  const now = performance.now() / 1000;
  setConn(state.bus, state.bus ? "bus: connected" : "bus: no router reachable");
  updateProcesses(state.processes);
  updateCams(state.cams);
  updateCamera(state);
  for (const [id, robot] of Object.entries(state.robots)) record(id, robot, now);
  if (state.field) {
    for (const r of state.field.robots) {
      if (r.missing) continue;
      const trail = (app.trails[r.id] = app.trails[r.id] || []);
      trail.push([now, r.x, r.y]);
      while (trail.length && trail[0][0] < now - TRAIL_WINDOW_S) trail.shift();
    }
  }
  updateRobots(state, now);
  updateLinks(state.links);
  updateRecording(state.recording);
  drawMap(state, now);
}

// Each process as its liveliness token says: alive while its session is open, down once it is gone.
function updateProcesses(processes) {
  const box = $("processes");
  const html = processes.map((p) => {
    const detail = `${p.role} on ${p.host}, pid ${p.pid}` + (p.restarts ? `, ${p.restarts} restarts` : "") +
                   (p.last_error ? `, last error: ${p.last_error}` : "");
    return `<span class="badge ${p.alive ? "ok" : "bad"}" data-process="${esc(p.label)}" data-alive="${p.alive}"
      title="${esc(detail)}">${esc(p.label)} ${p.alive ? "alive" : "down"}</span>`;
  }).join("");
  if (box.innerHTML !== html) box.innerHTML = html;
}

function esc(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}[c]));
}

// The camera's state as its service answers it; the live view says when it is stopped.
const NO_FRAMES_S = 2;
function updateCamera(state) {
  const cam = app.cam, st = (state.cameras || {})[cam];
  const status = $("camera-status"), overlay = $("live-overlay");
  let message = "";
  if (st && app.sourceShownFor !== cam) showSource(cam, st.source);
  if (st) {
    status.textContent = `camera ${cam}: ${st.running ? "running" : "stopped"}, source ${st.source} (${st.service})`;
    status.dataset.running = String(st.running);
    if (!st.running) message = "camera stopped";
  } else {
    status.textContent = cam ? `camera ${cam}: no answer` : "no camera answers";
    status.dataset.running = "";
  }
  if (!message && st && state.streaming && (st.last_frame_s === null || st.last_frame_s > NO_FRAMES_S)) {
    message = `no frames from ${cam}`;
  }
  overlay.textContent = message;
  overlay.hidden = !message;
}
function updateCams(cams) {
  const select = $("cam-select");
  const have = Array.from(select.options).map((o) => o.value).join(",");
  if (have !== cams.join(",")) {
    select.innerHTML = cams.map((c) => `<option value="${esc(c)}">${esc(c)}</option>`).join("");
    if (app.cam && cams.includes(app.cam)) select.value = app.cam;
    else if (cams.length) { app.cam = cams[0]; select.value = cams[0]; }
  }
  select.hidden = cams.length < 2;
}

// ---------------------------------------------------------------- robot panels and plots
const SERIES = {
  forces: [["goal_fr", "goal |F|", "#e67814"], ["obs_fr", "obstacle |F|", "#0082ff"]],
  angles: [["theta_dtg", "θ DTG °", "#e67814"], ["theta_oa", "θ OA °", "#0082ff"], ["theta_ref", "θ ref °", "#1eaa1e"]],
  wheels: [["cmd_vl", "VL cmd", "#00729e"], ["cmd_vr", "VR cmd", "#d55e00"],
           ["truth_vl", "VL meas", "#7fb8cf"], ["truth_vr", "VR meas", "#eaae7f"]],
};

function record(id, robot, now) {
  const h = (app.history[id] = app.history[id] || {t: []});
  const trace = robot.trace || {};
  const values = {
    goal_fr: trace.goal_fr, obs_fr: trace.obs_fr,
    theta_dtg: deg(trace.theta_dtg_rad), theta_oa: deg(trace.theta_oa_rad), theta_ref: deg(trace.theta_ref_rad),
    cmd_vl: robot.cmd && robot.cmd.vl, cmd_vr: robot.cmd && robot.cmd.vr,
    truth_vl: robot.truth && robot.truth.vl, truth_vr: robot.truth && robot.truth.vr,
  };
  h.t.push(now);
  for (const [name, value] of Object.entries(values)) (h[name] = h[name] || []).push(value ?? null);
  while (h.t.length && h.t[0] < now - PLOT_WINDOW_S) {
    h.t.shift();
    for (const name of Object.keys(values)) h[name].shift();
  }
}

function robotPanel(id) {
  let panel = $(`robot-${id}`);
  if (panel) return panel;
  panel = document.createElement("div");
  panel.className = "card robot";
  panel.id = `robot-${id}`;
  panel.innerHTML = `
    <h3>Robot ${id} <span class="state"></span>
      <button type="button" class="stop" data-act="stop">Stop robot ${id}</button>
      <button type="button" data-act="resume">Resume robot ${id}</button></h3>
    <div class="values"></div>
    <canvas width="540" height="90" data-plot="forces" aria-label="forces of robot ${id}"></canvas>
    <canvas width="540" height="90" data-plot="angles" aria-label="angles of robot ${id}"></canvas>
    <canvas width="540" height="90" data-plot="wheels" aria-label="wheel speeds of robot ${id}"></canvas>`;
  panel.querySelector('[data-act="stop"]').onclick = () => post("/api/halt", {halt: true, robots: [Number(id)]});
  panel.querySelector('[data-act="resume"]').onclick = () => post("/api/halt", {halt: false, robots: [Number(id)]});
  $("robots").appendChild(panel);
  const goalSelect = $("goal-robot");
  goalSelect.insertAdjacentHTML("beforeend", `<option value="${id}">${id}</option>`);
  return panel;
}

function updateRobots(state, now) {
  for (const [id, r] of Object.entries(state.robots)) {
    const panel = robotPanel(id);
    const t = r.truth || {};
    const trace = r.trace || {};
    const st = panel.querySelector(".state");
    st.textContent = r.halted ? "HALTED" : (r.mode || "");
    st.className = "state" + (r.halted ? " halted" : "");
    const rows = [
      ["mode", esc(r.mode || "–")], ["link", esc(r.link || "–")],
      ["cmd VL / VR", `${fmt(r.cmd && r.cmd.vl)} / ${fmt(r.cmd && r.cmd.vr)} mm/s`],
      ["meas VL / VR", `${fmt(t.vl)} / ${fmt(t.vr)} mm/s`],
      ["V ref", `${fmt(trace.v_mm_s)} mm/s`], ["θ ref", `${fmt(deg(trace.theta_ref_rad))}°`],
      ["goal", `${fmt(trace.goal_dist_mm)} mm`], ["obstacle", `${fmt(trace.obs_dist_mm)} mm`],
      ["w OA / GTr", `${fmt(trace.weight_oa, 2)} / ${fmt(trace.weight_gtr, 2)}`],
      ["failsafe", r.truth ? (t.failsafe ? "TRIPPED" : "ok") : "–"],
      ["frames ok", fmt(t.frames_ok)],
      ["capture→serial", r.latency_ms ? `${fmt(r.latency_ms.median, 1)} ms (max ${fmt(r.latency_ms.max, 0)})` : "–"],
    ];
    const html = rows.map(([k, v]) => `<span>${k}</span><span data-field="${k}">${v}</span>`).join("");
    panel.querySelector(".values").innerHTML = html;
    const h = app.history[id];
    for (const canvas of panel.querySelectorAll("canvas")) plot(canvas, h, SERIES[canvas.dataset.plot], now);
  }
}

function plot(canvas, h, series, now) {
  const g = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height, left = 40, right = 110, top = 6, bottom = 14;
  g.clearRect(0, 0, W, H);
  if (!h || !h.t.length) return;
  let lo = Infinity, hi = -Infinity;
  for (const [name] of series) for (const v of h[name] || []) if (v !== null) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  if (!Number.isFinite(lo)) return;
  if (hi - lo < 1e-6) { hi += 1; lo -= 1; }
  const x = (t) => left + (W - left - right) * (1 - (now - t) / PLOT_WINDOW_S);
  const y = (v) => top + (H - top - bottom) * (hi - v) / (hi - lo);
  g.strokeStyle = "#ccc"; g.lineWidth = 1;
  g.strokeRect(left, top, W - left - right, H - top - bottom);
  g.fillStyle = "#555"; g.font = "10px sans-serif";
  g.fillText(hi.toPrecision(3), 2, top + 8); g.fillText(lo.toPrecision(3), 2, H - bottom);
  g.fillText(`-${PLOT_WINDOW_S} s`, left, H - 2); g.fillText("now", W - right - 18, H - 2);
  if (lo < 0 && hi > 0) { g.strokeStyle = "#eee"; g.beginPath(); g.moveTo(left, y(0)); g.lineTo(W - right, y(0)); g.stroke(); }
  series.forEach(([name, label, colour], k) => {
    const values = h[name] || [];
    g.strokeStyle = colour; g.lineWidth = 1.5; g.beginPath();
    let pen = false;
    values.forEach((v, i) => {
      if (v === null) { pen = false; return; }
      if (pen) g.lineTo(x(h.t[i]), y(v)); else g.moveTo(x(h.t[i]), y(v));
      pen = true;
    });
    g.stroke();
    g.fillStyle = colour; g.fillText(label, W - right + 6, top + 10 + 12 * k);
  });
}

// One row per link, made once: the port and baud inputs keep what the operator types
// until Apply; otherwise they show what the radio says is in force.
function linkRow(name) {
  let row = $(`link-${name}`);
  if (row) return row;
  row = document.createElement("tr");
  row.id = `link-${name}`;
  row.innerHTML = `<td>${esc(name)}</td>
    <td><input class="port" data-field="port" aria-label="serial port of ${esc(name)}"></td>
    <td><input data-field="baud" type="number" min="50" step="1" aria-label="baud of ${esc(name)}"></td>
    <td><button type="button">Apply ${esc(name)}</button></td>
    <td data-stat="open"></td><td data-stat="fps"></td><td data-stat="bps"></td><td data-stat="dropped"></td>
    <td data-stat="p50"></td>`;
  for (const input of row.querySelectorAll("input")) input.oninput = () => { input.dataset.dirty = "1"; };
  row.querySelector("button").onclick = () => applySerial(name, row);
  const rows = [...$("links").tBodies[0].rows, row].sort((a, b) => a.id.localeCompare(b.id));
  $("links").tBodies[0].append(...rows);
  return row;
}

function updateLinks(links) {
  const info = (app.info && app.info.links) || {}, radios = (app.state && app.state.radios) || {};
  const names = new Set([...Object.keys(info), ...Object.keys(links), ...Object.keys(radios)]);
  for (const name of names) {
    const row = linkRow(name), s = links[name] || {}, r = radios[name] || info[name] || {};
    for (const input of row.querySelectorAll("input")) {
      const value = r[input.dataset.field];
      if (input.dataset.dirty !== "1" && document.activeElement !== input && value !== undefined) input.value = value;
    }
    const open = radios[name] ? radios[name].open : s.port_open;
    const stats = {open: open === undefined ? "–" : (open ? "yes" : "NO"), fps: fmt(s.frames_per_s, 1),
                   bps: fmt(s.bytes_per_s), dropped: fmt(s.commands_dropped), p50: fmt(s.latency_ms_p50, 1)};
    for (const [k, v] of Object.entries(stats)) {
      const cell = row.querySelector(`[data-stat="${k}"]`);
      if (cell.textContent !== v) cell.textContent = v;
    }
  }
}

async function applySerial(name, row) {
  const port = row.querySelector('[data-field="port"]').value.trim();
  const baud = Number(row.querySelector('[data-field="baud"]').value);
  const body = {link: name};
  if (port) body.port = port;
  if (Number.isInteger(baud) && baud > 0) body.baud = baud;
  const answer = await post("/api/radio", body);
  const v = answer.values || {};
  show($("radio-answer"), answer.applied, answer.applied ? `${name}: applied: ${v.port} at ${v.baud} baud`
                                                         : `${name}: rejected: ${answer.reason}`);
  for (const input of row.querySelectorAll("input")) {
    input.dataset.dirty = "";
    if (v[input.dataset.field] !== undefined) input.value = v[input.dataset.field];
  }
}

function updateRecording(recording) {
  if (!recording) return;
  $("cap-movie").textContent = recording.movie ? "Stop movie" : "Start movie";
  $("cap-log").textContent = recording.log ? "Stop variable log" : "Start variable log";
}

// ---------------------------------------------------------------- the field map
function mapGeometry(state) {
  const canvas = $("map");
  const info = (state && state.cam_info && state.cam_info[app.cam]) || null;
  const mm = (info && info.mm_per_px) || (state && state.mm_per_px) || 5;
  const widthMm = (info ? info.width : 640) * mm, heightMm = (info ? info.height : 480) * mm;
  const scale = Math.min(canvas.width / widthMm, canvas.height / heightMm);
  return {
    scale,
    toPx: (x, y) => [canvas.width / 2 + x * scale, canvas.height / 2 - y * scale],
    toMm: (u, v) => [(u - canvas.width / 2) / scale, (canvas.height / 2 - v) / scale],
  };
}

function drawMap(state, now) {
  const canvas = $("map"), g = canvas.getContext("2d");
  const m = mapGeometry(state);
  g.clearRect(0, 0, canvas.width, canvas.height);
  g.strokeStyle = "#d0cdc4"; g.lineWidth = 1;
  for (let mm = -5000; mm <= 5000; mm += 500) {
    const [u] = m.toPx(mm, 0), [, v] = m.toPx(0, mm);
    g.beginPath(); g.moveTo(u, 0); g.lineTo(u, canvas.height); g.stroke();
    g.beginPath(); g.moveTo(0, v); g.lineTo(canvas.width, v); g.stroke();
  }
  const f = state.field;
  if (!f) return;
  g.fillStyle = "#c62828cc";
  for (const o of f.obstacles) {
    g.beginPath();
    if (o.contour && o.contour.length > 2) {
      o.contour.forEach(([x, y], i) => { const [u, v] = m.toPx(x, y); if (i) g.lineTo(u, v); else g.moveTo(u, v); });
      g.closePath();
    } else {
      const [u, v] = m.toPx(o.x, o.y); g.arc(u, v, o.r * m.scale, 0, 2 * Math.PI);
    }
    g.fill();
  }
  if (f.goal) {
    const [u, v] = m.toPx(f.goal.x, f.goal.y);
    g.fillStyle = "#f08c00"; g.beginPath(); g.arc(u, v, Math.max(4, f.goal.r * m.scale), 0, 2 * Math.PI); g.fill();
    g.fillStyle = "#000"; g.font = "12px sans-serif"; g.fillText("goal", u + 8, v - 8);
  }
  for (const [id, trail] of Object.entries(app.trails)) {
    g.strokeStyle = "#37474f88"; g.lineWidth = 2; g.beginPath();
    trail.forEach(([, x, y], i) => { const [u, v] = m.toPx(x, y); if (i) g.lineTo(u, v); else g.moveTo(u, v); });
    g.stroke();
  }
  for (const r of f.robots) {
    if (r.missing) continue;
    const [u, v] = m.toPx(r.x, r.y), radius = 90 * m.scale;
    g.fillStyle = "#263238"; g.beginPath(); g.arc(u, v, radius, 0, 2 * Math.PI); g.fill();
    g.strokeStyle = "#fff"; g.lineWidth = 2; g.beginPath(); g.moveTo(u, v);
    g.lineTo(u + Math.cos(r.theta) * radius * 1.6, v - Math.sin(r.theta) * radius * 1.6); g.stroke();
    g.fillStyle = "#000"; g.font = "bold 13px sans-serif"; g.fillText(String(r.id), u + radius + 3, v + radius);
  }
}

$("map").addEventListener("click", async (event) => {
  const canvas = $("map"), rect = canvas.getBoundingClientRect();
  const u = (event.clientX - rect.left) * canvas.width / rect.width;
  const v = (event.clientY - rect.top) * canvas.height / rect.height;
  const [x, y] = mapGeometry(app.state).toMm(u, v);
  const robot = Number($("goal-robot").value);
  if (!Number.isFinite(robot) || $("goal-robot").value === "") return;
  await post("/api/goal", {robot, x_mm: x, y_mm: y});
});

// ---------------------------------------------------------------- controls
$("stop-all").onclick = () => post("/api/halt", {halt: true});
$("resume-all").onclick = () => post("/api/halt", {halt: false});
$("exit-program").onclick = () => { $("exit-answer").textContent = ""; $("exit-dialog").showModal(); };
$("exit-confirm").onclick = async () => {
  const answer = await post("/api/exit", {confirm: true});
  show($("exit-answer"), answer.ok, answer.ok ? "robot program ended" : answer.reason);
};
$("cam-select").onchange = (event) => {
  app.cam = event.target.value;
  if (app.socket && app.socket.readyState === WebSocket.OPEN) app.socket.send(JSON.stringify({cam: app.cam}));
};
$("view-toggle").onclick = () => {
  app.viewPaused = !app.viewPaused;
  $("view-toggle").textContent = app.viewPaused ? "Resume view" : "Pause view";
};

// The source chooser starts from what a camera uses, once per camera shown (not while typing).
function showSource(cam, source) {
  app.sourceShownFor = cam;
  const kind = source === "emulated" ? "emulated" : /^\d+$/.test(source) ? "device"
             : /^[a-z][a-z0-9+.-]*:\/\//i.test(source) ? "url" : "file";
  $("source-kind").value = kind;
  $("source-value").value = kind === "emulated" ? "" : source;
  $("source-kind").onchange();
}

// Camera: start, stop, source
async function cameraControl(body, what) {
  if (!app.cam) { show($("camera-answer"), false, "no camera to control"); return; }
  const answer = await post("/api/camera", Object.assign({cam: app.cam}, body));
  show($("camera-answer"), answer.applied, answer.applied ? `${what}: applied` : `${what}: rejected: ${answer.reason}`);
  if (answer.values && app.state) {
    app.state.cameras = app.state.cameras || {};
    app.state.cameras[app.cam] = Object.assign({last_frame_s: 0}, app.state.cameras[app.cam] || {}, answer.values,
                                               {service: answer.service});
    updateCamera(app.state);
  }
}
$("camera-stop").onclick = () => cameraControl({running: false}, "stop camera");
$("camera-start").onclick = () => cameraControl({running: true}, "start camera");
$("source-kind").onchange = () => {
  const kind = $("source-kind").value;
  $("source-value").hidden = kind === "emulated";
  $("source-value").placeholder = {device: "0", file: "/path/to/clip.avi", url: "rtsp://host/stream"}[kind] || "";
};
$("source-kind").onchange();
$("source-apply").onclick = () => {
  const kind = $("source-kind").value, value = $("source-value").value.trim();
  if (kind === "emulated") return cameraControl({source: "emulated"}, "source emulated");
  if (!value) return show($("camera-answer"), false, `give the ${$("source-kind").selectedOptions[0].text}`);
  if (kind === "device" && !/^\d+$/.test(value)) return show($("camera-answer"), false, "a device index is a number: 0, 1, …");
  if (kind === "url" && !/^[a-z][a-z0-9+.-]*:\/\//i.test(value)) return show($("camera-answer"), false, "a stream URL: rtsp://…, http://…");
  return cameraControl({source: value}, `source ${value}`);
};

$("navigator-apply").onclick = async () => {
  const answer = await post("/api/params/planner", {values: {navigator: $("navigator").value}});
  show($("navigator-answer"), answer.applied, answer.applied ? `navigator ${$("navigator").value} in use` : answer.reason);
};

// Capture
async function capture(action, label) {
  const answer = await post(`/api/capture/${action}`);
  show($("capture-answer"), answer.ok, answer.ok ? `${label}: ${answer.file || "done"}` : answer.reason);
  if (answer.recording) updateRecording(answer.recording);
  refreshFiles();
}
$("cap-snapshot").onclick = () => capture("snapshot", "snapshot");
$("cap-history").onclick = () => capture("motion_history", "motion history");
$("cap-movie").onclick = () => {
  const on = app.state && app.state.recording && app.state.recording.movie;
  capture(on ? "movie_stop" : "movie_start", on ? "movie saved" : "recording movie");
  if (app.state && app.state.recording) app.state.recording.movie = on ? null : "…";
};
$("cap-log").onclick = () => {
  const on = app.state && app.state.recording && app.state.recording.log;
  capture(on ? "log_stop" : "log_start", on ? "log saved" : "logging variables");
  if (app.state && app.state.recording) app.state.recording.log = on ? null : "…";
};

async function refreshFiles() {
  const response = await fetch("/api/files");
  const data = await response.json();
  $("files").innerHTML = data.files.map((f) =>
      `<li><a href="/files/${encodeURIComponent(f.name)}" download>${f.name}</a> (${(f.bytes / 1024).toFixed(1)} kB)</li>`).join("");
}

// Parameter dialogs: fields from the service's own answer (what is in force now).
function fieldsFor(container, values) {
  container.innerHTML = "";
  for (const [name, value] of Object.entries(values).sort()) {
    if (name === "navigator") continue;
    const label = document.createElement("label");
    label.textContent = name; label.htmlFor = `p-${container.id}-${name}`;
    let input;
    if (typeof value === "boolean") {
      input = document.createElement("select");
      input.innerHTML = '<option value="true">true</option><option value="false">false</option>';
      input.value = String(value);
    } else {
      input = document.createElement("input");
      input.type = typeof value === "number" ? "number" : "text";
      if (typeof value === "number") input.step = "any";
      input.value = String(value);
    }
    input.id = `p-${container.id}-${name}`; input.name = name;
    input.dataset.kind = typeof value; input.dataset.original = String(value);
    container.append(label, input);
  }
}

function changedValues(container, all = false) {
  const values = {};
  for (const input of container.querySelectorAll("input, select")) {
    if (!all && input.value === input.dataset.original) continue;
    const kind = input.dataset.kind;
    values[input.name] = kind === "number" ? Number(input.value) : kind === "boolean" ? input.value === "true" : input.value;
  }
  return values;
}

async function openParams(service) {
  const dialog = $(`${service}-dialog`), answerBox = $(`${service}-answer`);
  answerBox.textContent = "asking…"; answerBox.className = "answer";
  // The last opening's fields go: typed into while asking, they would be overwritten by the answer.
  $(`${service}-fields`).innerHTML = "";
  dialog.showModal();
  const response = await fetch(`/api/params/${service}`);
  const answer = await response.json();
  if (!answer.values) { show(answerBox, false, answer.reason); return; }
  fieldsFor($(`${service}-fields`), answer.values);
  answerBox.textContent = "";
  if (service === "vision") preview();
}

async function applyParams(service) {
  const values = changedValues($(`${service}-fields`));
  const answerBox = $(`${service}-answer`);
  if (!Object.keys(values).length) { show(answerBox, true, "nothing changed"); return; }
  const answer = await post(`/api/params/${service}`, {values});
  if (answer.applied) {
    show(answerBox, true, `applied: ${Object.entries(values).map(([k, v]) => `${k}=${v}`).join(", ")}`);
    fieldsFor($(`${service}-fields`), answer.values);
  } else {
    show(answerBox, false, `rejected: ${answer.reason}`);
  }
}

let previewTimer = null;
function preview() {
  clearTimeout(previewTimer);
  previewTimer = setTimeout(() => post("/api/preview", {on: true, values: changedValues($("vision-fields"), true)}), 150);
}

$("open-planner").onclick = () => openParams("planner");
$("open-vision").onclick = () => openParams("vision");
$("planner-apply").onclick = () => applyParams("planner");
$("vision-apply").onclick = () => applyParams("vision");
$("vision-fields").addEventListener("input", preview);
$("vision-dialog").addEventListener("close", () => post("/api/preview", {on: false}));

async function start() {
  const response = await fetch("/api/info");
  app.info = await response.json();
  $("navigator").innerHTML = app.info.navigators.map((n) => `<option value="${n}">${n}</option>`).join("");
  refreshFiles();
  connect();
  const planner = await (await fetch("/api/params/planner")).json();
  if (planner.values && planner.values.navigator) $("navigator").value = planner.values.navigator;
}

start();
