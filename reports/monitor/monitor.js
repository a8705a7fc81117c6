// The mission monitor: the run log's entries, applied in order, drawn as the tree, the
// belief, the pads, the tower and the tables. Entries come over a WebSocket (live, or a
// replay served by `trusstouch monitor`) or are embedded in the page (a static replay).
"use strict";

const config = JSON.parse(document.getElementById("tt-config").textContent);
const STATUS_CLASS = { RUNNING: "running", SUCCESS: "success", FAILURE: "failure", INVALID: "invalid" };

let entries = [];        // every entry received, in order
let shownIndex = -1;     // the entry the page shows (replay: the slider's)
let following = true;    // live: always the newest
let state = fresh();
let appliedUpTo = -1;
let drawPending = false;
let lastDraw = 0;
const MIN_FRAME_MS = 50;  // at most 20 frames a second: enough to watch, light on the CPU
const drawn = {};         // what each panel last drew (a panel whose data is unchanged is left)
const collapsed = new Set();  // subtrees folded by the viewer
const decided = new Set();    // nodes whose default (folded below depth 2) is set
let treeVersion = -1, drawnTreeVersion = -2;
window.ttLatencies = [];  // seconds from a snapshot being sent to its being on screen
window.ttRendered = 0;    // frames drawn (tests and the benchmark read these)

function fresh() {
  return {
    tick: 0, time_s: 0, nodes: new Map(), root: null, status: new Map(), message: new Map(),
    belief: null, grid: null, grasp: null, climber: null, pose: null, world: null,
    recognitions: [], steps: [], events: [], treeVersion: 0, sentAt: null,
    dirty: new Set(),  // nodes changed since the tree was last drawn
  };
}

function apply(st, e) {
  st.tick = e.tick; st.time_s = e.time_s; st.sentAt = e.sent_at ?? null;
  if (e.tree) {
    st.nodes = new Map();
    for (const n of e.tree) st.nodes.set(n.id, { ...n, children: [] });
    for (const n of st.nodes.values()) {
      const p = st.nodes.get(n.parent);
      if (p) p.children.push(n.id);
    }
    st.root = e.tree.length ? e.tree[0].id : null;
    st.treeVersion += 1;
  }
  for (const c of e.changed || []) {
    st.dirty.add(c.id);
    st.status.set(c.id, c.status);
    st.message.set(c.id, c.message);
    const refused = /denied|refus/i.test(c.message || "");
    if (c.status === "FAILURE" || refused) {
      st.events.push({ tick: e.tick, time_s: e.time_s, node: c.node, status: c.status, message: c.message });
    }
  }
  if ("belief" in e) st.belief = e.belief;
  for (const k of ["grid", "grasp", "climber", "pose", "world", "steps"]) if (e[k] !== undefined) st[k] = e[k];
  if (e.recognition) st.recognitions.push({ ...e.recognition, tick: e.tick });
}

function stateAt(index) {
  if (index < appliedUpTo) { state = fresh(); appliedUpTo = -1; drawnTreeVersion = -2; }
  for (let i = appliedUpTo + 1; i <= index; i++) apply(state, entries[i]);
  appliedUpTo = index;
  return state;
}

function receive(batch) {
  entries.push(...batch);
  if (following) shownIndex = entries.length - 1;
  scheduleDraw();
}

function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  const wait = Math.max(0, MIN_FRAME_MS - (performance.now() - lastDraw));
  setTimeout(() => requestAnimationFrame(() => {
    drawPending = false; lastDraw = performance.now(); draw();
  }), wait);
}

// ---- drawing -------------------------------------------------------------------------

const $ = (id) => document.getElementById(id);
const esc = (t) => String(t ?? "").replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));

function draw() {
  const slider = $("slider");
  slider.max = Math.max(0, entries.length - 1);
  if (shownIndex < 0) { $("tick").textContent = "waiting for the mission"; return; }
  slider.value = shownIndex;
  const st = stateAt(shownIndex);
  $("tick").textContent = `tick ${st.tick} · ${st.time_s.toFixed(1)} s`;
  $("tick").dataset.tick = st.tick;
  drawTree(st);
  // A panel is drawn again only when its data changed (the state object is replaced then).
  const panels = [
    [drawSafety, [st.climber]], [drawBelief, [st.belief, st.grid]], [drawPads, [st.grasp]],
    [drawTower, [st.world, st.pose, st.climber, st.steps]],
    [drawTables, [st.steps, st.recognitions.length, st.events.length, st.world]],
  ];
  for (const [panel, data] of panels) {
    const seen = drawn[panel.name];
    if (seen && seen.state === st && seen.data.every((d, i) => d === data[i])) continue;
    drawn[panel.name] = { state: st, data };
    panel(st);
  }
  if (st.sentAt && following) window.ttLatencies.push(Date.now() / 1000 - st.sentAt);
  window.ttRendered += 1;
}

let rows = new Map();  // node id -> its row in the drawn tree

function drawTree(st) {
  const box = $("tree");
  let ids = st.dirty;
  if (st.treeVersion !== drawnTreeVersion) {
    drawnTreeVersion = st.treeVersion;
    box.innerHTML = st.root === null ? "" : `<ul>${treeRow(st, st.root, 0)}</ul>`;
    rows = new Map([...box.querySelectorAll("li[data-id]")].map((li) => [Number(li.dataset.id), li]));
    ids = rows.keys();
  }
  for (const id of ids) {
    const row = rows.get(id);
    if (!row) continue;
    const status = st.status.get(id) || "INVALID";
    const line = row.firstElementChild;
    if (row.dataset.status !== status) {
      row.dataset.status = status;
      line.className = "node " + STATUS_CLASS[status];
    }
    const msg = st.message.get(id) || "";
    const m = line.querySelector(".msg");
    if (m.textContent !== msg) m.textContent = msg;
  }
  st.dirty = new Set();
}

function treeRow(st, id, depth) {
  const n = st.nodes.get(id);
  if (!decided.has(id)) {
    decided.add(id);
    if (depth >= 2 && n.children.length) collapsed.add(id);
  }
  const open = !collapsed.has(id);
  const toggle = n.children.length ? `<span class="toggle" data-toggle="${id}">${open ? "▾" : "▸"}</span>` : `<span class="toggle"></span>`;
  const kids = n.children.length ? `<ul${open ? "" : " hidden"}>${n.children.map((c) => treeRow(st, c, depth + 1)).join("")}</ul>` : "";
  return `<li data-id="${id}" data-status="INVALID"><div class="node invalid">${toggle}<span class="kind ${n.kind}">${n.kind[0]}</span><span class="name">${esc(n.name)}</span><span class="msg"></span></div>${kids}</li>`;
}

$("tree").addEventListener("click", (ev) => {
  const t = ev.target.closest("[data-toggle]");
  if (!t) return;
  const id = Number(t.dataset.toggle);
  const list = t.closest("li").querySelector(":scope > ul");
  if (collapsed.has(id)) { collapsed.delete(id); list.hidden = false; t.textContent = "▾"; }
  else { collapsed.add(id); list.hidden = true; t.textContent = "▸"; }
});

function drawSafety(st) {
  const c = st.climber;
  if (!c) { $("safety").innerHTML = `<span class="muted">a gripper alone (no climbing robot)</span>`; return; }
  $("safety").innerHTML = [0, 1].map((g) => {
    const role = c.root === g ? "holds the robot" : "free";
    const cls = c.holding[g] ? (c.secure[g] ? "secure" : "insecure") : "open";
    const what = c.holding[g] ? (c.secure[g] ? "secure" : "holding, NOT secure") : "open";
    return `<div class="gripper ${cls}" data-gripper="${g}"><b>gripper ${g}</b> ${role}: ${what}</div>`;
  }).join("");
}

function drawBelief(st) {
  const b = st.belief, g = st.grid;
  $("confidence").textContent = b ? `${b.best} at ${b.aoa_deg.toFixed(0)}°, p = ${b.confidence.toFixed(3)} after ${b.grasps} grasp${b.grasps === 1 ? "" : "s"}` : "no grasp yet";
  $("next-turn").textContent = g && g.next_shift_deg !== null && g.next_shift_deg !== undefined ? `next turn ${g.next_shift_deg > 0 ? "+" : ""}${g.next_shift_deg.toFixed(0)}°` : (g ? "done" : "");
  const canvas = $("heatmap"), ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (!g) return;
  const rows = g.members.length, cols = g.aoas_deg.length, left = 96, top = 4;
  const w = (canvas.width - left - 70) / cols, h = (canvas.height - top - 18) / rows;
  let peak = 0;
  for (const r of g.p) for (const v of r) peak = Math.max(peak, v);
  ctx.font = "11px sans-serif"; ctx.textBaseline = "middle";
  g.members.forEach((m, i) => {
    ctx.fillStyle = "#222"; ctx.textAlign = "right"; ctx.fillText(m, left - 4, top + (i + 0.5) * h);
    let marginal = 0;
    g.p[i].forEach((v, j) => {
      marginal += v;
      const x = peak > 0 ? v / peak : 0;
      ctx.fillStyle = `rgb(${255 - 200 * x}, ${255 - 120 * x}, ${255 - 30 * x})`;
      ctx.fillRect(left + j * w, top + i * h, Math.ceil(w), Math.ceil(h));
    });
    ctx.fillStyle = "#3a6"; ctx.fillRect(canvas.width - 66, top + i * h + 2, 60 * marginal, h - 4);
  });
  ctx.fillStyle = "#222"; ctx.textAlign = "center";
  for (let j = 0; j < cols; j += 6) ctx.fillText(`${g.aoas_deg[j].toFixed(0)}°`, left + (j + 0.5) * w, canvas.height - 8);
  canvas.dataset.grasps = b ? b.grasps : 0;
}

function drawPads(st) {
  const canvas = $("pads"), ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const g = st.grasp;
  $("strokes").textContent = g ? `strokes ${g.encoder_mm.map((v) => v.toFixed(1)).join(" / ")} mm` : "";
  if (!g) return;
  const n = g.fsr.length, w = canvas.width / n;
  ctx.font = "10px sans-serif"; ctx.textAlign = "center";
  g.fsr.forEach((v, i) => {
    const h = (canvas.height - 16) * Math.max(0, v) / 1023;
    ctx.fillStyle = v > 0 ? "#d84" : "#ccc";
    ctx.fillRect(i * w + 2, canvas.height - 14 - h, w - 4, h);
    ctx.fillStyle = "#222"; ctx.fillText(String(i), i * w + w / 2, canvas.height - 3);
  });
  canvas.dataset.fsr = g.fsr.join(",");
}

// A wireframe of the tower, turned by dragging: yaw about the vertical, pitch about the view.
const view = { yaw: 0.7, pitch: 0.35 };
let dragging = null;
$("tower").addEventListener("mousedown", (e) => { dragging = [e.clientX, e.clientY]; });
window.addEventListener("mouseup", () => { dragging = null; });
window.addEventListener("mousemove", (e) => {
  if (!dragging) return;
  view.yaw += (e.clientX - dragging[0]) * 0.01;
  view.pitch = Math.max(-1.5, Math.min(1.5, view.pitch + (e.clientY - dragging[1]) * 0.01));
  dragging = [e.clientX, e.clientY];
  drawTower(stateAt(shownIndex));
});

function project(p, scale, cx, cy, centre) {
  const x = p[0] - centre[0], y = p[1] - centre[1], z = p[2] - centre[2];
  const c = Math.cos(view.yaw), s = Math.sin(view.yaw);
  const x1 = c * x - s * y, y1 = s * x + c * y;
  const cp = Math.cos(view.pitch), sp = Math.sin(view.pitch);
  const z1 = cp * z - sp * y1;
  return [cx + scale * x1, cy - scale * z1];
}

function drawTower(st) {
  const canvas = $("tower"), ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const tower = st.world && st.world.tower;
  if (!tower) {
    const row = st.world && st.world.row;
    ctx.font = "13px sans-serif"; ctx.fillStyle = "#222";
    (row || []).forEach((m, i) => {
      const here = st.pose && st.pose.index === i;
      ctx.fillStyle = here ? "#c50" : "#222";
      ctx.fillText(`${here ? "▶ " : "  "}${i}: ${m.member} at ${m.aoa_deg}°`, 12, 24 + 20 * i);
    });
    return;
  }
  const pts = tower.members.flatMap((m) => [m.start, m.end]);
  const lo = [0, 1, 2].map((k) => Math.min(...pts.map((p) => p[k])));
  const hi = [0, 1, 2].map((k) => Math.max(...pts.map((p) => p[k])));
  const centre = lo.map((v, k) => (v + hi[k]) / 2);
  const scale = 0.8 * Math.min(canvas.width, canvas.height) / Math.max(...hi.map((v, k) => v - lo[k]));
  const cx = canvas.width / 2, cy = canvas.height / 2;
  const climbed = new Set(st.steps.map((s) => s.member));
  for (const m of tower.members) {
    const a = project(m.start, scale, cx, cy, centre), b = project(m.end, scale, cx, cy, centre);
    ctx.strokeStyle = climbed.has(m.name) ? "#2a7" : "#999";
    ctx.lineWidth = climbed.has(m.name) ? 3 : 1.2;
    ctx.beginPath(); ctx.moveTo(...a); ctx.lineTo(...b); ctx.stroke();
  }
  (st.pose || []).forEach((g, i) => {
    if (!g || !g.point) return;
    const p = project(g.point, scale, cx, cy, centre);
    const holding = st.climber && st.climber.holding[i];
    ctx.fillStyle = holding ? (st.climber.secure[i] ? "#c50" : "#e90") : "#888";
    ctx.beginPath(); ctx.arc(p[0], p[1], 6, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = "#222"; ctx.font = "11px sans-serif"; ctx.fillText(`g${i} ${g.member}`, p[0] + 8, p[1] - 6);
  });
  const held = (st.pose || []).filter(Boolean);
  if (held.length === 2) {
    const [a, b] = held.map((g) => project(g.point, scale, cx, cy, centre));
    ctx.strokeStyle = "#c50"; ctx.setLineDash([4, 3]); ctx.beginPath(); ctx.moveTo(...a); ctx.lineTo(...b); ctx.stroke(); ctx.setLineDash([]);
  }
}

function drawTables(st) {
  const profile = new Map(((st.world && st.world.tower && st.world.tower.members) || []).map((m) => [m.name, m.profile]));
  const row = (st.world && st.world.row) || [];
  let rows;
  if (st.steps.length) {
    rows = st.steps.map((s) => [s.member, profile.get(s.member) ?? "?", s.recognised, s.aoa_deg, s.confidence, s.grasps]);
  } else {
    rows = st.recognitions.map((r, i) => [String(i), row[i] ? row[i].member : "?", r.member, r.aoa_deg, r.confidence, r.grasps]);
  }
  $("recognitions").innerHTML = rows.map(([where, truth, got, aoa, p, n]) => {
    const ok = truth === "?" ? "" : truth === got ? "ok" : "wrong";
    return `<tr class="${ok}"><td>${esc(where)}</td><td>${esc(truth)}</td><td>${esc(got)}</td><td>${Number(aoa).toFixed(0)}°</td><td>${Number(p).toFixed(3)}</td><td>${n}</td></tr>`;
  }).join("");
  // A check (a condition, named "...?") that fails is the tree's control flow: shown muted.
  const kind = (e) => (e.status !== "FAILURE" ? "refusal" : e.node.endsWith("?") ? "check" : "failure");
  $("events").innerHTML = st.events.slice(-50).reverse().map((e) => `<li class="${kind(e)}">tick ${e.tick} · ${esc(e.node)}: ${esc(e.message)}</li>`).join("");
}

// ---- sources -------------------------------------------------------------------------

function setConnection(text, cls) {
  const c = $("connection");
  c.textContent = text; c.className = cls; c.dataset.state = cls;
}

$("slider").addEventListener("input", (e) => {
  shownIndex = Number(e.target.value);
  following = shownIndex === entries.length - 1;
  scheduleDraw();
});

let playing = null;
function step() {
  if (shownIndex >= entries.length - 1) { pause(); return; }
  const dt = entries[shownIndex + 1].time_s - entries[shownIndex].time_s;
  shownIndex += 1; following = false; scheduleDraw();
  playing = setTimeout(step, Math.min(1000, Math.max(16, 1000 * dt / Number($("speed").value))));
}
function pause() { clearTimeout(playing); playing = null; $("play").textContent = "play"; }
$("play").addEventListener("click", () => {
  if (playing) { pause(); return; }
  if (shownIndex >= entries.length - 1) shownIndex = 0;
  $("play").textContent = "pause"; step();
});

function connect() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.kind === "reset") {
      entries = []; state = fresh(); appliedUpTo = -1; drawnTreeVersion = -2;
      document.title = msg.title; $("title").textContent = msg.title;
      receive(msg.entries);
      if (msg.mode === "replay") { following = false; shownIndex = 0; document.body.classList.add("replay"); }
    } else if (msg.kind === "entries") {
      receive(msg.entries);
    }
    if (msg.status) setConnection(msg.status, msg.status);
  };
  ws.onclose = () => { setConnection("reconnecting", "reconnecting"); setTimeout(connect, 1000); };
}

if (config.mode === "static") {
  document.body.classList.add("replay");
  setConnection("replay", "replay");
  entries = JSON.parse(document.getElementById("tt-entries").textContent);
  shownIndex = 0; following = false; scheduleDraw();
} else {
  connect();
}
