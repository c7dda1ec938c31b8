// appl teach: the page. Draws the live frames the server streams, turns key / button / gamepad
// presses into feedback for the tick on screen, and tells the server whether anyone is watching.
// Served by `appl ros teach --dashboard`, it is a read-only dashboard of the robot session
// instead (hello.session.robot): the teaching controls are removed and nothing is sent.
"use strict";

const PALETTE = ["#7f7f7f", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#d62728"];
const HEARTBEAT_MS = 250;
const TIMELINE_WINDOWS = 240;
const ROBOT_VIEW_M = 6; // the robot dashboard shows this far around the robot, m
const ROBOT_TRAIL = 4000;

const $ = (id) => document.getElementById(id);
const app = {
  ws: null, seq: 0, role: null, info: null, prev: null, cur: null, state: "ready", reason: null, mode: "negative-only",
  speed: 1, trail: [], trailTrial: -1, timeline: [], acks: [], errors: [], labels: [], trials: [], deploys: [],
  gamepad: { index: null, state: "none", pressed: {} },
  robot: false, lastPose: null, drawn: { beams: 0, frames: 0 },
};
window.applTeach = app; // for the end-to-end test and the curious

function colour(set) { return set === null || set === undefined ? "#444" : PALETTE[set % PALETTE.length]; }

// ---------------------------------------------------------------- connection
function connect() {
  const ws = new WebSocket(`ws://${location.host}/ws`);
  app.ws = ws;
  ws.onopen = () => { $("conn").textContent = "live"; $("conn").className = "badge ok"; app.seq = 0; sendAttention(); };
  ws.onclose = () => {
    $("conn").textContent = "offline — reconnecting"; $("conn").className = "badge warn";
    setTimeout(connect, 1000);
  };
  ws.onmessage = (e) => handle(JSON.parse(e.data));
}

function send(msg) {
  if (!app.ws || app.ws.readyState !== WebSocket.OPEN) return false;
  msg.seq = ++app.seq;
  app.ws.send(JSON.stringify(msg));
  return true;
}

function handle(m) {
  switch (m.type) {
    case "hello": return hello(m);
    case "frame": return app.robot ? robotFrame(m) : frame(m);
    case "state": return stateMsg(m);
    case "ack": return ack(m);
    case "label": return label(m);
    case "trial": app.trials.push(m); app.lastEnded = "trial"; return renderTrials();
    case "deploy": app.deploys.push(m); app.lastEnded = "deploy"; return renderDeploy();
    case "saved": return toast(m.error ? `saving the model failed: ${m.error}` : `model saved: ${m.path}`, !!m.error);
    case "error": app.errors.push(m); return toast(m.message, true);
  }
}

function hello(m) {
  app.role = m.role;
  app.info = m.session;
  app.trials = m.session.trials.slice();
  app.deploys = m.session.deploys.slice();
  if (m.session.robot) return robotHello(m);
  $("world").textContent = `${m.session.world} · ${m.session.method} · exploration ${Math.round(100 * m.session.explore_rate)}% · log ${m.session.log}`;
  $("role").textContent = m.role === "teacher" ? "you are teaching" : "read-only";
  $("role").className = "badge " + (m.role === "teacher" ? "ok" : "warn");
  document.body.classList.toggle("viewer", m.role !== "teacher");
  $("banner").hidden = !m.message;
  $("banner").textContent = m.message || "";
  $("mode").value = m.session.mode;
  renderTrials(); renderDeploy();
  resize();
  sendAttention();
}

function frame(f) {
  f.at = performance.now();
  app.prev = app.cur && app.cur.trial === f.trial && app.cur.state === f.state ? app.cur : f;
  app.cur = f;
  if (f.trial !== app.trailTrial || f.time < (app.trail.length ? app.trail[app.trail.length - 1].t : 0) || f.state.startsWith("deploy") !== app.trailDeploy) {
    app.trail = []; app.trailTrial = f.trial; app.trailDeploy = f.state.startsWith("deploy");
  }
  const last = app.trail[app.trail.length - 1];
  if (!last || Math.hypot(last.x - f.pose[0], last.y - f.pose[1]) > 0.02) app.trail.push({ x: f.pose[0], y: f.pose[1], t: f.time, c: colour(f.set) });
  renderPanel(f);
}

function stateMsg(m) {
  app.state = m.state; app.reason = m.reason; app.mode = m.mode; app.speed = m.speed;
  $("mode").value = m.mode;
  $("speed").value = String(m.speed);
  $("good").hidden = m.mode !== "explicit";
  const names = { ready: "ready", teaching: "teaching", paused: "paused", between_trials: "between trials", deploy_learned: "deploying: learned policy", deploy_default: "deploying: Default DWA" };
  $("state").textContent = (names[m.state] || m.state) + (m.reason ? ` — ${m.reason}` : "");
  renderOverlay();
}

function ack(m) {
  app.acks.push(m);
  toast(`${m.value} recorded for tick ${m.tick} (½ s window ${m.window})${m.counted ? "" : " — not counted: that window was cut by a pause"}`);
}

function label(l) {
  app.labels.push(l);
  app.timeline.push(l);
  if (app.timeline.length > TIMELINE_WINDOWS) app.timeline.shift();
  drawTimeline();
}

// ---------------------------------------------------------------- feedback input
function feedback(value, source) {
  if (app.role !== "teacher" || !app.cur) return;
  if (app.state !== "teaching") return toast("feedback is taken while a trial is taught", true);
  if (app.mode === "negative-only" && value === "good") return toast("negative-only mode: silence already means good", true);
  send({ type: "feedback", tick: app.cur.tick, value, source });
  const b = $(value);
  b.classList.add("flash");
  setTimeout(() => b.classList.remove("flash"), 180);
}

function control(action) { if (app.role === "teacher") send({ type: "control", action }); }

document.addEventListener("keydown", (e) => {
  if (app.role !== "teacher") return;
  if (e.repeat || e.ctrlKey || e.metaKey || e.altKey) return;
  const k = e.key.toLowerCase();
  const act = {
    b: () => feedback("bad", "key"), g: () => feedback("good", "key"),
    " ": () => control(app.state === "teaching" || app.state.startsWith("deploy") ? "pause" : "start"),
    n: () => control("next_trial"), d: () => control("deploy"), s: () => control("save"),
    "+": () => stepSpeed(1), "=": () => stepSpeed(1), "-": () => stepSpeed(-1),
  }[k];
  if (act) { e.preventDefault(); act(); }
});

function stepSpeed(d) {
  const opts = [0.25, 0.5, 1, 2, 4];
  const i = Math.max(0, Math.min(opts.length - 1, opts.indexOf(app.speed) + d));
  send({ type: "speed", value: opts[i] });
}

$("good").onclick = () => feedback("good", "button");
$("bad").onclick = () => feedback("bad", "button");
$("start").onclick = () => control("start");
$("pause").onclick = () => control("pause");
$("next").onclick = () => control("next_trial");
$("save").onclick = () => control("save");
$("deploy").onclick = () => control("deploy");
$("speed").onchange = (e) => send({ type: "speed", value: Number(e.target.value) });
$("mode").onchange = (e) => send({ type: "mode", value: e.target.value });

// Gamepad (standard / Xbox layout): A = buttons[0] = good, B = buttons[1] = bad.
function pollGamepad() {
  const pads = navigator.getGamepads ? navigator.getGamepads() : [];
  for (const pad of pads) {
    if (!pad) continue;
    for (const [i, value] of [[0, "good"], [1, "bad"]]) {
      const down = !!(pad.buttons[i] && pad.buttons[i].pressed);
      const key = `${pad.index}:${i}`;
      if (down && !app.gamepad.pressed[key]) {
        if (app.gamepad.index !== pad.index) { app.gamepad.index = pad.index; app.gamepad.state = "connected"; sendAttention(); }
        feedback(value, "gamepad");
      }
      app.gamepad.pressed[key] = down;
    }
  }
}
window.addEventListener("gamepadconnected", (e) => {
  if (app.gamepad.index === null || app.gamepad.index === e.gamepad.index) { app.gamepad.index = e.gamepad.index; app.gamepad.state = "connected"; }
  toast(`gamepad connected: ${e.gamepad.id} (A = good, B = bad)`);
  sendAttention();
});
window.addEventListener("gamepaddisconnected", (e) => {
  if (e.gamepad.index === app.gamepad.index) { app.gamepad.state = "disconnected"; toast("the gamepad disconnected — paused", true); sendAttention(); }
});

// Attention: the heartbeat, sent often and at once on any change.
function sendAttention() {
  // Not before the hello says what this page is; never on the robot dashboard, which teaches nothing.
  if (!app.role || app.robot) return;
  send({ type: "attention", visible: document.visibilityState === "visible", focused: document.hasFocus(), gamepad: app.gamepad.state });
}
document.addEventListener("visibilitychange", sendAttention);
window.addEventListener("focus", sendAttention);
window.addEventListener("blur", sendAttention);
setInterval(sendAttention, HEARTBEAT_MS);

// ---------------------------------------------------------------- panels
function toast(text, err) {
  const t = $("toast");
  t.textContent = text; t.className = err ? "err" : "";
  clearTimeout(t.timer);
  t.timer = setTimeout(() => { t.textContent = ""; }, 4000);
}

function fmt(v, d = 2) { return v === null || v === undefined || Number.isNaN(v) ? "—" : Number(v).toFixed(d); }

function renderPanel(f) {
  const info = app.info; if (!info) return;
  $("set-name").innerHTML = `<span class="swatch" style="background:${colour(f.set)}"></span>${f.set_name}`;
  $("explore").textContent = f.exploring ? "exploring (random pick)" : (f.state === "teaching" ? "policy's pick" : "");
  $("explore").className = "badge" + (f.exploring ? " on" : "");
  $("theta").innerHTML = info.params.map((p, i) => `<tr><td>${p}</td><td class="num">${fmt(f.theta[i], Number.isInteger(f.theta[i]) ? 0 : 2)}</td></tr>`).join("");
  $("predictions").innerHTML = info.library.map((s, i) => {
    const p = f.predictions[i];
    return `<div class="pred ${f.set === i ? "active" : ""}"><span class="name"><span class="swatch" style="background:${colour(i)}"></span>${s.name}</span>` +
      `<span class="bar"><div style="width:${Number.isNaN(p) || p === null ? 0 : 100 * p}%;background:${colour(i)}"></div></span><span>${fmt(p)}</span></div>`;
  }).join("");
  $("learned").textContent = `${f.samples} labels (${f.good} good, ${f.bad} bad) · ${f.updates} updates · loss ${fmt(f.loss, 3)}`;
  const l = f.last_label;
  $("last-label").textContent = l ? `last bad label (window ${l.window}, ${l.set_name}): P(good) was ${fmt(l.predicted_then)}, now ${fmt(l.predicted_now)}` : "";
  if (app.state !== f.state) { app.state = f.state; app.reason = f.reason; renderOverlay(); }
}

function renderTrials() {
  $("trials").querySelector("tbody").innerHTML = app.trials.map((t) =>
    `<tr><td>${t.trial}</td><td>${t.outcome}</td><td class="num">${fmt(t.time_s, 1)} s</td><td class="num">${t.good}</td><td class="num">${t.bad}</td></tr>`).join("");
}

function renderDeploy() {
  const d = app.deploys[app.deploys.length - 1];
  $("deploy-result").innerHTML = d ? `<h2>Deploy (same world and seed, after ${d.samples} labels)</h2><div class="compare">` +
    `<div><div>learned policy</div><div class="t">${fmt(d.learned.time_s, 1)} s</div><div class="muted">${d.learned.outcome}</div></div>` +
    `<div><div>Default DWA</div><div class="t">${fmt(d.default.time_s, 1)} s</div><div class="muted">${d.default.outcome}</div></div></div>` : "";
  renderOverlay();
}

function renderOverlay() {
  const o = $("overlay");
  let title = "", text = "";
  if (app.robot) {
    if (app.state === "paused") { title = "Teaching paused"; text = app.reason || ""; }
    else if (app.state === "stopped") { title = "Stopped"; text = app.reason || ""; }
    o.hidden = !title;
    $("overlay-title").textContent = title;
    $("overlay-text").textContent = text;
    return;
  }
  const lastTrial = app.trials[app.trials.length - 1];
  if (app.state === "ready") { title = "Ready"; text = "Press Start (Space) to begin trial 1, then press Bad (B) whenever the robot drives badly."; }
  else if (app.state === "paused") { title = "Paused"; text = (app.reason || "") + " — press Start (Space) to go on."; }
  else if (app.state === "between_trials") {
    const d = app.deploys[app.deploys.length - 1];
    if (app.lastEnded === "deploy" && d) {
      title = `Deployed: learned ${d.learned.outcome} in ${fmt(d.learned.time_s, 1)} s · Default ${d.default.outcome} in ${fmt(d.default.time_s, 1)} s`;
    } else {
      title = lastTrial ? `Trial ${lastTrial.trial}: ${lastTrial.outcome} in ${fmt(lastTrial.time_s, 1)} s` : "Done";
    }
    text = "Start (Space) the next trial, or Deploy (D) to compare the learned policy with Default.";
  }
  o.hidden = !title;
  $("overlay-title").textContent = title;
  $("overlay-text").textContent = text;
}

// ---------------------------------------------------------------- drawing
const canvas = $("canvas"), ctx = canvas.getContext("2d");
const tl = $("timeline"), tctx = tl.getContext("2d");
let view = { s: 1, ox: 0, oy: 0 };

function resize() {
  const dpr = window.devicePixelRatio || 1;
  for (const c of [canvas, tl]) { c.width = c.clientWidth * dpr; c.height = c.clientHeight * dpr; }
  if (app.info && app.info.bounds) { // the robot dashboard has no world bounds: it follows the robot
    const [x0, y0, x1, y1] = app.info.bounds;
    const s = Math.min(canvas.width / (x1 - x0), canvas.height / (y1 - y0));
    view = { s, ox: (canvas.width - s * (x1 - x0)) / 2 - s * x0, oy: (canvas.height + s * (y1 - y0)) / 2 + s * y0 };
  }
  drawTimeline();
}
window.addEventListener("resize", resize);

const X = (x) => view.ox + view.s * x;
const Y = (y) => view.oy - view.s * y;

function pose() {
  const a = app.prev, b = app.cur;
  if (!b) return null;
  if (!a || a === b) return b.pose;
  const span = Math.max(1, b.at - a.at);
  const u = Math.min(1, (performance.now() - b.at) / span);
  let dy = b.pose[2] - a.pose[2];
  dy = Math.atan2(Math.sin(dy), Math.cos(dy));
  return [a.pose[0] + u * (b.pose[0] - a.pose[0]), a.pose[1] + u * (b.pose[1] - a.pose[1]), a.pose[2] + u * dy];
}

// The world does not move: draw it once per size into an offscreen canvas.
let layer = null;
function worldLayer(info) {
  if (layer && layer.width === canvas.width && layer.height === canvas.height && layer.info === info) return layer;
  layer = document.createElement("canvas");
  layer.width = canvas.width; layer.height = canvas.height; layer.info = info;
  const c = layer.getContext("2d");
  c.fillStyle = "#3b3b3b";
  for (const [x, y, r] of info.obstacles) { c.beginPath(); c.arc(X(x), Y(y), Math.max(1, r * view.s), 0, 2 * Math.PI); c.fill(); }
  c.strokeStyle = "#2ca02c"; c.lineWidth = 2;
  c.beginPath(); c.arc(X(info.goal[0]), Y(info.goal[1]), info.success_radius * view.s, 0, 2 * Math.PI); c.stroke();
  c.fillStyle = "#2ca02c"; c.font = `${12 * (window.devicePixelRatio || 1)}px system-ui`; c.fillText("goal", X(info.goal[0]) + 6, Y(info.goal[1]) - 6);
  return layer;
}

function draw() {
  if (app.robot) { drawRobot(); requestAnimationFrame(draw); return; }
  pollGamepad();
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const info = app.info, f = app.cur;
  if (info) ctx.drawImage(worldLayer(info), 0, 0);
  if (f && info) {
    ctx.lineWidth = 4 * (window.devicePixelRatio || 1) * 0.6;
    for (let i = 1; i < app.trail.length; i++) {
      const p = app.trail[i - 1], q = app.trail[i];
      ctx.strokeStyle = q.c; ctx.beginPath(); ctx.moveTo(X(p.x), Y(p.y)); ctx.lineTo(X(q.x), Y(q.y)); ctx.stroke();
    }
    if (f.plan.length > 1) {
      ctx.strokeStyle = "rgba(31,119,180,.8)"; ctx.lineWidth = 2; ctx.setLineDash([6, 4]); ctx.beginPath();
      f.plan.forEach(([x, y], i) => (i ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y))));
      ctx.stroke(); ctx.setLineDash([]);
    }
    ctx.fillStyle = "#d62728";
    for (const [x, y] of f.laser) ctx.fillRect(X(x) - 1.5, Y(y) - 1.5, 3, 3);
    const p = pose();
    ctx.save(); ctx.translate(X(p[0]), Y(p[1])); ctx.rotate(-p[2]);
    ctx.fillStyle = colour(f.set); ctx.strokeStyle = "#111"; ctx.lineWidth = 1;
    for (const [cx, cy, hx, hy] of info.footprint) {
      ctx.fillRect((cx - hx) * view.s, -(cy + hy) * view.s, 2 * hx * view.s, 2 * hy * view.s);
      ctx.strokeRect((cx - hx) * view.s, -(cy + hy) * view.s, 2 * hx * view.s, 2 * hy * view.s);
    }
    ctx.strokeStyle = "#fff"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(0, 0); ctx.lineTo(0.3 * view.s, 0); ctx.stroke();
    ctx.restore();
    ctx.fillStyle = "#111"; ctx.font = `${13 * (window.devicePixelRatio || 1)}px system-ui`;
    const who = f.state.startsWith("deploy") ? (f.state === "deploy_learned" ? "deploy: learned policy" : "deploy: Default DWA")
      : f.state === "between_trials" && app.lastEnded === "deploy" ? "deploy: Default DWA (ended)" : `trial ${f.trial}`;
    ctx.fillText(`${who} · ${fmt(f.traversal_s, 1)} s · v ${fmt(f.velocity[0])} m/s · ${app.speed}×`, 10, 20 * (window.devicePixelRatio || 1));
  }
  requestAnimationFrame(draw);
}

function drawTimeline() {
  const w = tl.width, h = tl.height;
  tctx.clearRect(0, 0, w, h);
  const n = TIMELINE_WINDOWS, cw = w / n;
  app.timeline.forEach((l, i) => {
    tctx.fillStyle = l.value === "bad" ? "#d62728" : l.value === "good" ? "#2ca02c" : "#2a3540";
    const hh = l.value === "bad" ? h : h * 0.55;
    tctx.fillRect(i * cw, h - hh, Math.max(1, cw - 1), hh);
  });
}

// ---------------------------------------------------------------- the robot dashboard
function robotHello(m) {
  const s = m.session;
  if (!app.robot) {
    app.robot = true;
    document.body.classList.add("robot");
    // Controls that would do nothing here are not offered at all.
    document.querySelectorAll(".teach-only").forEach((e) => e.remove());
    document.querySelectorAll(".robot-only").forEach((e) => { e.hidden = false; });
    document.title = "appl ros teach — robot dashboard";
    document.querySelector("h1 span").textContent = "ros teach";
    $("theta-title").textContent = "θ applied";
  }
  $("world").textContent = `robot · ${s.node} · ${s.method} · ${s.mode} · exploration ${Math.round(100 * s.explore_rate)}% · log ${s.log}`;
  $("role").textContent = "read-only dashboard"; $("role").className = "badge warn";
  $("banner").hidden = !m.message;
  $("banner").textContent = m.message || "";
  const j = s.joystick;
  $("robot-joy").textContent = `· joystick ${j.topic} (bad = button ${j.bad}${s.mode === "explicit" ? `, good = ${j.good}` : ""}, next trial = ${j.next_trial})`;
  renderTrials(); renderDeploy();
  resize();
}

function robotFrame(f) {
  f.at = performance.now();
  app.prev = app.cur && app.cur.pose && f.pose ? app.cur : f;
  app.cur = f;
  if (f.trial !== app.trailTrial) { app.trail = []; app.trailTrial = f.trial; }
  if (f.pose) {
    app.lastPose = f.pose;
    const last = app.trail[app.trail.length - 1];
    if (!last || Math.hypot(last.x - f.pose[0], last.y - f.pose[1]) > 0.02) {
      app.trail.push({ x: f.pose[0], y: f.pose[1], c: colour(f.applied ? f.applied.set : null) });
      if (app.trail.length > ROBOT_TRAIL) app.trail.shift();
    }
  }
  app.state = f.state; app.reason = f.reason; app.mode = f.mode;
  renderRobotPanel(f);
  renderOverlay();
}

function esc(t) { return String(t).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]); }

function renderRobotPanel(f) {
  const info = app.info; if (!info) return;
  const names = { teaching: "teaching", paused: "paused", stopped: "stopped" };
  $("robot-state").textContent = `${names[f.state] || f.state}${f.reason ? ` — ${f.reason}` : ""} · trial ${f.trial} (${fmt(f.trial_s, 1)} s)`;
  $("robot-state").className = "state " + (f.state === "teaching" ? "ok" : "warn");
  $("robot-inputs").textContent = f.inputs ? `no observation: ${f.inputs} — θ stays, no half-second is judged`
    : `scan ${f.scan.length} beams · plan ${f.plan.length} points · local goal ${fmt(f.goal_direction * 180 / Math.PI, 0)}°`;
  $("robot-pose").textContent = f.pose ? `odometry x ${fmt(f.pose[0])} m, y ${fmt(f.pose[1])} m, yaw ${fmt(f.pose[2] * 180 / Math.PI, 0)}° · v ${fmt(f.velocity[0])} m/s, ω ${fmt(f.velocity[1])} rad/s` : "";
  const a = f.applied;
  $("set-name").innerHTML = a ? `<span class="swatch" style="background:${colour(a.set)}"></span>${esc(a.set_name)}` : "— (no θ applied yet)";
  $("explore").textContent = a ? (a.exploring ? "exploring (random pick)" : "policy's pick") : "";
  $("explore").className = "badge" + (a && a.exploring ? " on" : "");
  $("theta").innerHTML = a ? info.params.map((p, i) => `<tr><td>${p}</td><td class="num">${fmt(a.theta[i], Number.isInteger(a.theta[i]) ? 0 : 2)}</td></tr>`).join("") +
    `<tr><td class="muted">applied at</td><td class="num">t=${fmt(a.at, 1)} s</td></tr>` +
    (f.apply_error ? `<tr><td colspan="2" class="err">${esc(f.apply_error)}</td></tr>` : "") : "";
  const l = f.labels;
  $("robot-labels").innerHTML = `<div class="good"><b>${l.good}</b>good</div><div class="bad"><b>${l.bad}</b>bad</div><div><b>${l.unlabelled}</b>no label</div>`;
  $("robot-presses").querySelector("tbody").innerHTML = f.presses.length ? f.presses.slice().reverse().map((p) =>
    `<tr><td>t=${fmt(p.time, 1)} s</td><td>${p.value}</td><td>window ${p.window}</td><td>${p.counted ? "" : "not counted"}</td></tr>`).join("")
    : `<tr><td class="muted">none yet</td></tr>`;
  const L = f.learner;
  $("robot-learner").textContent = `${L.samples} labelled samples · ${L.updates} updates · loss ${fmt(L.loss, 3)}`;
  const s = f.saves.last;
  $("robot-saves").textContent = `${f.saves.count} model saves` + (s ? ` · last at t=${fmt(s.time, 1)} s: ${s.error ? `failed — ${s.error}` : s.path}` : " (after each trial and on exit)");
}

// The robot dashboard's view: centred on the robot, odometry axes (x right, y up), rings every metre.
function drawRobot() {
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const info = app.info, f = app.cur;
  if (!info || !f) return;
  const dpr = window.devicePixelRatio || 1;
  const s = Math.min(canvas.width, canvas.height) / (2 * ROBOT_VIEW_M);
  const cx = canvas.width / 2, cy = canvas.height / 2;
  const p = (f.pose && pose()) || app.lastPose || [0, 0, 0];
  const SX = (x) => cx + s * (x - p[0]), SY = (y) => cy - s * (y - p[1]);
  ctx.strokeStyle = "#e2e2da"; ctx.lineWidth = 1;
  for (let r = 1; r <= ROBOT_VIEW_M * 1.5; r++) { ctx.beginPath(); ctx.arc(cx, cy, r * s, 0, 2 * Math.PI); ctx.stroke(); }
  ctx.lineWidth = 2.4 * dpr;
  for (let i = 1; i < app.trail.length; i++) {
    const a = app.trail[i - 1], b = app.trail[i];
    ctx.strokeStyle = b.c; ctx.beginPath(); ctx.moveTo(SX(a.x), SY(a.y)); ctx.lineTo(SX(b.x), SY(b.y)); ctx.stroke();
  }
  if (f.plan.length > 1) {
    ctx.strokeStyle = "rgba(31,119,180,.8)"; ctx.lineWidth = 2; ctx.setLineDash([6, 4]); ctx.beginPath();
    f.plan.forEach(([x, y], i) => (i ? ctx.lineTo(SX(x), SY(y)) : ctx.moveTo(SX(x), SY(y))));
    ctx.stroke(); ctx.setLineDash([]);
  }
  let beams = 0;
  if (f.pose && f.scan.length > 1) {
    const L = info.scan, [mx, my, myaw] = L.mount;
    const lx = p[0] + mx * Math.cos(p[2]) - my * Math.sin(p[2]), ly = p[1] + mx * Math.sin(p[2]) + my * Math.cos(p[2]);
    const step = (L.angle_max - L.angle_min) / (f.scan.length - 1);
    const at = (i, r) => { const a = p[2] + myaw + L.angle_min + i * step; return [SX(lx + r * Math.cos(a)), SY(ly + r * Math.sin(a))]; };
    // What the laser sees as free, out to each return (or the networks' clip).
    ctx.fillStyle = "rgba(214,39,40,.07)"; ctx.beginPath(); ctx.moveTo(SX(lx), SY(ly));
    f.scan.forEach((r, i) => { const [x, y] = at(i, r === null ? L.clip : Math.min(r, L.clip)); ctx.lineTo(x, y); });
    ctx.closePath(); ctx.fill();
    ctx.fillStyle = "#d62728";
    f.scan.forEach((r, i) => {
      if (r === null || r > L.range_max) return;
      const [x, y] = at(i, r);
      ctx.fillRect(x - 1.5 * dpr, y - 1.5 * dpr, 3 * dpr, 3 * dpr);
      beams++;
    });
  }
  app.drawn = { beams, frames: app.drawn.frames + 1 };
  ctx.save(); ctx.translate(SX(p[0]), SY(p[1])); ctx.rotate(-p[2]);
  ctx.fillStyle = colour(f.applied ? f.applied.set : null); ctx.strokeStyle = "#111"; ctx.lineWidth = 1;
  for (const [bx, by, hx, hy] of info.footprint) {
    ctx.fillRect((bx - hx) * s, -(by + hy) * s, 2 * hx * s, 2 * hy * s);
    ctx.strokeRect((bx - hx) * s, -(by + hy) * s, 2 * hx * s, 2 * hy * s);
  }
  ctx.strokeStyle = "#fff"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(0, 0); ctx.lineTo(0.3 * s, 0); ctx.stroke();
  if (f.goal_direction !== null && f.goal_direction !== undefined) {
    // The local goal direction g, in the robot frame.
    const g = f.goal_direction, e = 1.2 * s, ex = e * Math.cos(g), ey = -e * Math.sin(g);
    ctx.strokeStyle = "#2ca02c"; ctx.fillStyle = "#2ca02c"; ctx.lineWidth = 2.5 * dpr;
    ctx.beginPath(); ctx.moveTo(0, 0); ctx.lineTo(ex, ey); ctx.stroke();
    const h = 0.15 * s, a = Math.atan2(ey, ex);
    ctx.beginPath(); ctx.moveTo(ex, ey);
    ctx.lineTo(ex - h * Math.cos(a - 0.4), ey - h * Math.sin(a - 0.4)); ctx.lineTo(ex - h * Math.cos(a + 0.4), ey - h * Math.sin(a + 0.4));
    ctx.closePath(); ctx.fill();
  }
  ctx.restore();
  ctx.fillStyle = "#111"; ctx.font = `${13 * dpr}px system-ui`;
  const v = f.velocity ? `v ${fmt(f.velocity[0])} m/s` : "no odometry";
  ctx.fillText(`trial ${f.trial} · ${fmt(f.trial_s, 1)} s · ${v} · ${f.state} · rings every 1 m`, 10, 20 * dpr);
}

connect();
resize();
requestAnimationFrame(draw);
