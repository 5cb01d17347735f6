// The tdcr dashboard page: WebSocket to `tdcr ui`, the robot drawn with three.js, the panels.
//
// The server sends a "hello" (the robot's description and the fault catalog), then telemetry
// frames (shapes computed on the host from the measured cables), "control" (who drives), "log"
// and "result" (the answer to a command). The page sends commands; only the driving page's are
// obeyed, except the e-stop, which every page may send at any time (button or space bar).

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const $ = (id) => document.getElementById(id);
const SEGMENT_COLORS = [0x2760c4, 0xd9822b, 0x2b9f6b, 0x9b59b6, 0xc0392b, 0x16a2b8];
const MM = 1000;

const state = {
  description: null, frame: null, you: null, driving: false, driver: null,
  ws: null, nextId: 1, pending: new Map(), mode: "translate",
  wantControl: false, // this page took control: it asks again after a reconnect (if still free)
};
// Measurements for tests and the benchmark (host-to-page latency, in ms of the shared wall clock).
const stats = { frames: 0, arrival: [], rendered: [], server: [], renders: 0, estops: [], draw: [] };
window.tdcr = { state, stats };

const wallNow = () => performance.timeOrigin + performance.now();
const keep = (list, value) => { list.push(value); if (list.length > 5000) list.splice(0, list.length - 5000); };
function setText(el, text) { if (el.textContent !== text) el.textContent = text; }
const mm = (v) => (Math.round(v * MM * 10) / 10 + 0).toFixed(1); // m -> mm text, never "-0.0"
function fmtPoint(p) { return p ? p.map(mm).join(", ") + " mm" : "–"; }

// --- connection --------------------------------------------------------------------------------

function connect() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  state.ws = ws;
  ws.onopen = () => { linkBadge("connected", "good"); };
  ws.onclose = () => {
    linkBadge("disconnected: retrying", "bad");
    state.driving = false; updateControl();
    for (const [, pending] of state.pending) pending.reject(new Error("connection closed"));
    state.pending.clear();
    setTimeout(connect, 1000);
  };
  ws.onmessage = (event) => {
    const message = JSON.parse(event.data);
    if (message.type === "telemetry") onTelemetry(message);
    else if (message.type === "hello") onHello(message);
    else if (message.type === "control") onControl(message);
    else if (message.type === "log") onLog(message.entries);
    else if (message.type === "result") onResult(message);
  };
}

function linkBadge(text, kind) {
  const el = $("link-state");
  setText(el, text);
  el.className = `badge ${kind}`;
}

function send(message) {
  if (state.ws && state.ws.readyState === WebSocket.OPEN) { state.ws.send(JSON.stringify(message)); return true; }
  return false;
}

function command(op, args = {}) {
  const id = state.nextId++;
  return new Promise((resolve, reject) => {
    if (!send({ type: "command", id, op, args })) { reject(new Error("not connected")); return; }
    state.pending.set(id, { resolve, reject, op });
  });
}

function onResult(message) {
  const pending = state.pending.get(message.id);
  if (message.op === "estop" || pending === undefined) {
    showResult(message.ok ? (message.message || "done") : message.message, !message.ok);
  }
  if (pending === undefined) return;
  state.pending.delete(message.id);
  if (message.ok) pending.resolve(message); else pending.reject(new Error(message.message));
}

function showResult(text, error = false) {
  const el = $("command-result");
  setText(el, text);
  el.title = text;
  el.classList.toggle("error", error);
}

// A command from a button: the answer goes to the header line.
async function run(op, args = {}) {
  try {
    const result = await command(op, args);
    if (result.message) showResult(result.message);
    return result;
  } catch (error) {
    showResult(error.message, true);
    return null;
  }
}

function estop(event) {
  // Both ways at once: the WebSocket is the fastest, the POST works while it reconnects.
  send({ type: "estop", id: state.nextId++ });
  // When the press reached the page (the input event's time) and when it was sent, wall ms.
  keep(stats.estops, { pressed: event ? performance.timeOrigin + event.timeStamp : wallNow(), sent: wallNow() });
  fetch("/api/estop", { method: "POST" }).catch(() => {});
  showResult("E-STOP sent");
}

// --- hello, control, log -----------------------------------------------------------------------

function onHello(message) {
  state.description = message.description;
  state.you = message.you;
  setText($("robot-name"), message.description.robot);
  document.title = `tdcr · ${message.description.robot}`;
  view.build(message.description);
  const actuator = $("actuator");
  actuator.replaceChildren(...Array.from({ length: message.description.actuators }, (_, i) => {
    const option = document.createElement("option");
    option.value = i;
    option.textContent = `${i} (segment ${message.description.tendon_segment[i]})`;
    return option;
  }));
  const controllers = $("param-controller");
  controllers.replaceChildren(...message.description.controllers.map((c) => {
    const option = document.createElement("option");
    option.value = c.index;
    option.textContent = c.name;
    return option;
  }));
  if (state.wantControl) send({ type: "take" });
  const home = message.description.home_tip;
  ["x", "y", "z"].forEach((axis, i) => { $(`move-${axis}`).value = mm(home[i]); });
}

function onControl(message) {
  if (message.driver && !message.driving) state.wantControl = false; // another page took it
  state.driving = message.driving;
  state.driver = message.driver;
  updateControl(message.watchers);
}

function updateControl(watchers) {
  const text = state.driving ? "you drive" : state.driver ? `${state.driver.label} drives` : "nobody drives";
  setText($("control-state"), text + (watchers ? ` · ${watchers} page${watchers > 1 ? "s" : ""} open` : ""));
  $("take-control").hidden = state.driving;
  $("take-control").disabled = state.driver !== null && !state.driving;
  $("release-control").hidden = !state.driving;
  for (const el of document.querySelectorAll(".drive")) el.disabled = !state.driving;
  updateButtons();
}

function onLog(entries) {
  const list = $("log");
  for (const entry of entries) {
    const item = document.createElement("li");
    item.className = `sev-${entry.severity}`;
    const time = document.createElement("span");
    time.className = "time";
    time.textContent = new Date(entry.t * 1000).toLocaleTimeString();
    item.append(time, `${entry.component ? `[${entry.component}] ` : ""}${entry.text}`);
    list.append(item);
  }
  while (list.children.length > 300) list.firstChild.remove();
  list.scrollTop = list.scrollHeight;
}

// --- telemetry -----------------------------------------------------------------------------------

function onTelemetry(frame) {
  const previous = state.frame;
  state.frame = frame;
  stats.frames += 1;
  keep(stats.arrival, wallNow() - frame.t * 1000);
  keep(stats.server, (frame.sent - frame.t) * 1000); // of that, in the server before sending
  if (!previous || previous.t !== frame.t) frame.fresh = true;
  // Drawn and shown once per display frame, the newest only: a busy page skips frames instead
  // of queueing them (and falling behind the robot).
  view.show(frame);
}

function updatePanels(frame) {
  const tbody = $("controllers").tBodies[0];
  while (tbody.rows.length < frame.controllers.length) {
    const row = tbody.insertRow();
    for (let i = 0; i < 5; i++) row.insertCell();
    row.cells[3].className = "num"; row.cells[4].className = "num";
  }
  const faults = new Map();
  frame.controllers.forEach((c, i) => {
    const row = tbody.rows[i];
    setText(row.cells[0], c.name);
    const silent = c.silent_s > 1.5 ? ` (silent ${c.silent_s.toFixed(1)} s)` : "";
    const badge = `<span class="badge state-${c.state}">${c.state}</span>${silent}`;
    if (row.cells[1].dataset.html !== badge) { row.cells[1].innerHTML = badge; row.cells[1].dataset.html = badge; }
    const chips = c.faults.map((f) => `<span class="chip${f === "NOT_HOMED" ? " condition" : ""}">${f}</span>`).join("");
    if (row.cells[2].dataset.html !== chips) { row.cells[2].innerHTML = chips || "none"; row.cells[2].dataset.html = chips; }
    const loss = c.loss;
    setText(row.cells[3], `${loss.received} / ${loss.lost}` +
      (loss.transport_loss_rate != null ? ` (${(loss.transport_loss_rate * 100).toFixed(2)} %)` : ""));
    setText(row.cells[4], loss.setpoints_rejected == null ? "–" : String(loss.setpoints_rejected));
    for (const f of c.faults) { if (!faults.has(f)) faults.set(f, []); faults.get(f).push(c.name); }
  });
  renderFaults(faults);
  const tip = frame.shape && frame.shape.tip;
  setText($("tip"), fmtPoint(tip));
  setText($("target-tip"), fmtPoint(frame.target_tip));
  const session = frame.session;
  setText($("session-state"), session.active ? "armed: holding the pose, jog or move" :
    session.error ? `stopped: ${session.error}` : "not streaming (arm to jog or move)");
  const messages = session.active ? session.messages.slice(-3).join("\n") : "";
  if ($("session-messages").dataset.text !== messages) {
    $("session-messages").dataset.text = messages;
    $("session-messages").replaceChildren(...(session.active ? session.messages.slice(-3) : []).map((m) => {
      const li = document.createElement("li"); li.textContent = m; return li;
    }));
  }
  const recording = frame.recording;
  setText($("record-state"), recording.active ? `recording to ${recording.path}: ${recording.rows} rows` :
    recording.last ? `last: ${recording.last}` : "not recording");
  updateButtons();
}

function renderFaults(faults) {
  const key = JSON.stringify([...faults]);
  const box = $("faults");
  if (box.dataset.key === key) return;
  box.dataset.key = key;
  const catalog = (state.description && state.description.faults) || {};
  box.replaceChildren(...[...faults].map(([name, where]) => {
    const item = document.createElement("div");
    item.className = `fault${name === "NOT_HOMED" ? " condition" : ""}`;
    item.dataset.fault = name;
    const text = catalog[name] || "no description in the dialect";
    const [meaning, remedy] = text.split(/\s*Remedy:\s*/);
    const head = document.createElement("div");
    head.innerHTML = `<b>${name}</b> on ${where.join(", ")}: `;
    head.append(meaning);
    item.append(head);
    if (remedy) {
      const line = document.createElement("div");
      line.className = "remedy";
      line.textContent = `Remedy: ${remedy}`;
      item.append(line);
    }
    return item;
  }));
}

function updateButtons() {
  const frame = state.frame;
  const armed = Boolean(frame && frame.session.active);
  const drive = state.driving;
  for (const el of document.querySelectorAll(".jog, #straight, #move")) el.disabled = !drive || !armed;
  $("arm").disabled = !drive || armed;
  $("disarm").disabled = !drive;
  const recording = Boolean(frame && frame.recording.active);
  $("record-start").disabled = !drive || recording;
  $("record-stop").disabled = !drive || !recording;
  for (const el of document.querySelectorAll("#jog-pad .z")) el.disabled = el.disabled || state.mode === "tilt";
}

// --- the 3D view -----------------------------------------------------------------------------------

class RobotView {
  constructor(canvas) {
    this.canvas = canvas;
    this.dirty = true;
    this.pending = null;
    try {
      this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
      if (softwareRenderer(this.renderer)) {
        // A CPU rasterizer (no GPU, e.g. headless or a VM): multisampling and high-DPI would
        // cost the page's main thread more than the frames are worth. A fresh canvas, as a
        // canvas keeps the context (and its antialias choice) it was first given.
        this.renderer.dispose();
        const fresh = canvas.cloneNode(false);
        canvas.replaceWith(fresh);
        this.canvas = canvas = fresh;
        this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
        this.software = true;
      }
    } catch (error) {
      const message = $("view-message");
      message.hidden = false;
      message.textContent = `3D view unavailable (no WebGL in this browser: ${error.message}); everything else works`;
      this.renderer = null;
      return;
    }
    // A CPU rasterizer draws a quarter of the pixels (half the resolution): every frame of a
    // moving robot costs it the whole canvas, and the page must keep up with 20 frames a second.
    this.renderer.setPixelRatio(this.software ? 0.5 : Math.min(window.devicePixelRatio, 2));
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xe9edf2);
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.005, 20);
    this.camera.up.set(0, 0, 1); // the robot's base frame: z along the backbone
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.addEventListener("change", () => this.request());
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8090a0, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(0.5, -0.6, 1.2);
    this.scene.add(sun);
    const grid = new THREE.GridHelper(0.6, 12, 0x9aa5b1, 0xc9d0d8);
    grid.rotation.x = Math.PI / 2; // into the base x-y plane
    this.scene.add(grid);
    this.scene.add(new THREE.AxesHelper(0.08)); // base frame: x red, y green, z blue
    new ResizeObserver(() => this.resize()).observe(canvas.parentElement);
    this.resize();
  }

  build(description) {
    if (!this.renderer) return;
    if (this.robot) this.scene.remove(this.robot);
    this.robot = new THREE.Group();
    this.scene.add(this.robot);
    this.description = description;
    const radius = Math.max(...description.segments.map((s) => s.tendon_radius)) * 1.2;
    const plate = new THREE.Mesh(new THREE.CylinderGeometry(radius * 1.3, radius * 1.3, 0.006, 40),
      new THREE.MeshLambertMaterial({ color: 0x59636f }));
    plate.rotation.x = Math.PI / 2;
    plate.position.z = -0.003;
    this.robot.add(plate);
    this.backbones = description.segments.map((_, k) => {
      const mesh = new THREE.Mesh(new THREE.BufferGeometry(),
        new THREE.MeshLambertMaterial({ color: SEGMENT_COLORS[k % SEGMENT_COLORS.length] }));
      this.robot.add(mesh);
      return mesh;
    });
    this.disks = description.segments.map((segment, k) => {
      const count = (segment.sections || 8) + 1;
      const geometry = new THREE.CylinderGeometry(segment.tendon_radius * 1.2, segment.tendon_radius * 1.2, 0.004, 32);
      const material = new THREE.MeshLambertMaterial({ color: 0xd7dce2, transparent: true, opacity: 0.85 });
      const mesh = new THREE.InstancedMesh(geometry, material, count + 1);
      mesh.count = 0;
      mesh.frustumCulled = false; // its bounds would be those of the first (empty) frame
      this.robot.add(mesh);
      return mesh;
    });
    this.tendons = description.tendon_segment.map((k) => {
      const line = new THREE.Line(new THREE.BufferGeometry(),
        new THREE.LineBasicMaterial({ color: SEGMENT_COLORS[k % SEGMENT_COLORS.length] }));
      this.robot.add(line);
      return line;
    });
    this.ghost = new THREE.Line(new THREE.BufferGeometry(),
      new THREE.LineBasicMaterial({ color: 0x8e44ad, transparent: true, opacity: 0.8 }));
    this.robot.add(this.ghost);
    this.tip = new THREE.Mesh(new THREE.SphereGeometry(0.006, 20, 12), new THREE.MeshLambertMaterial({ color: 0x222831 }));
    this.target = new THREE.Mesh(new THREE.SphereGeometry(0.008, 16, 10),
      new THREE.MeshBasicMaterial({ color: 0x8e44ad, wireframe: true }));
    this.robot.add(this.tip, this.target);
    this.length = description.segments.reduce((sum, s) => sum + s.length, 0);
    this.resetView();
    this.applyToggles();
  }

  resetView() {
    if (!this.renderer) return;
    const l = this.length || 0.3;
    this.camera.position.set(1.1 * l, -1.6 * l, 0.9 * l);
    this.controls.target.set(0, 0, 0.45 * l);
    this.controls.update();
    this.request();
  }

  applyToggles() {
    if (!this.robot) return;
    for (const line of this.tendons) line.visible = $("show-tendons").checked;
    for (const mesh of this.disks) mesh.visible = $("show-disks").checked;
    const ghost = $("show-ghost").checked;
    this.ghost.visible = ghost && this.hasGhost;
    this.target.visible = ghost && this.hasTarget;
    if (this.workspace) this.workspace.visible = $("show-workspace").checked;
    this.request();
  }

  async showWorkspace() {
    if (!this.robot || this.workspace) { this.applyToggles(); return; }
    const response = await fetch("/api/workspace");
    const { points } = await response.json();
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.Float32BufferAttribute(points.flat(), 3));
    this.workspace = new THREE.Points(geometry, new THREE.PointsMaterial({ color: 0x7f8c9a, size: 0.003, transparent: true, opacity: 0.45 }));
    this.robot.add(this.workspace);
    this.applyToggles();
  }

  show(frame) {
    this.pending = frame;
    this.schedule();
  }

  request() { // the scene changed (camera, toggles): draw it again
    this.dirty = true;
    this.schedule();
  }

  schedule() {
    if (!this.scheduled) {
      this.scheduled = true;
      requestAnimationFrame(() => this.draw());
    }
  }

  resize() {
    if (!this.renderer) return;
    const parent = this.canvas.parentElement;
    this.renderer.setSize(parent.clientWidth, parent.clientHeight, false);
    this.camera.aspect = parent.clientWidth / Math.max(parent.clientHeight, 1);
    this.camera.updateProjectionMatrix();
    this.request();
  }

  draw() {
    const began = performance.now();
    this.scheduled = false;
    const frame = this.pending;
    this.pending = null;
    if (frame) updatePanels(frame);
    if (frame && this.robot) this.update(frame);
    if (this.renderer && this.dirty) {
      this.renderer.render(this.scene, this.camera);
      stats.renders += 1;
    }
    this.dirty = false;
    if (frame && frame.fresh) keep(stats.rendered, wallNow() - frame.t * 1000);
    keep(stats.draw, performance.now() - began);
  }

  update(frame) {
    // Only what changed is rebuilt, and the scene is drawn again only then: a still robot
    // costs the page (and a CPU rasterizer) nothing.
    const shape = frame.shape;
    let changed = false;
    if (shape && shape.segments && shape.key !== this.shapeKey) {
      this.shapeKey = shape.key;
      changed = true;
      shape.segments.forEach((segment, k) => {
        const points = segment.backbone.map((p) => new THREE.Vector3(...p));
        const curve = new THREE.CatmullRomCurve3(points);
        this.backbones[k].geometry.dispose();
        this.backbones[k].geometry = new THREE.TubeGeometry(curve, points.length * 3, 0.005, 10, false);
        const disks = this.disks[k];
        const matrix = new THREE.Matrix4();
        const up = new THREE.Vector3(0, 1, 0);
        const quaternion = new THREE.Quaternion();
        const scale = new THREE.Vector3(1, 1, 1);
        segment.disks.forEach((d, i) => {
          quaternion.setFromUnitVectors(up, new THREE.Vector3(d[3], d[4], d[5]).normalize());
          matrix.compose(new THREE.Vector3(d[0], d[1], d[2]), quaternion, scale);
          disks.setMatrixAt(i, matrix);
        });
        disks.count = segment.disks.length;
        disks.instanceMatrix.needsUpdate = true;
      });
      (shape.tendons || []).forEach((points, i) => setLine(this.tendons[i], points));
      this.tip.position.set(...shape.tip);
    }
    const hasShape = Boolean(shape && shape.segments);
    if (this.tip.visible !== hasShape) { this.tip.visible = hasShape; changed = true; }
    const ghost = frame.ghost && frame.ghost.segments ? frame.ghost : null;
    if (ghost && ghost.key !== this.ghostKey) {
      this.ghostKey = ghost.key;
      setLine(this.ghost, ghost.segments.flatMap((s, k) => (k === 0 ? s.backbone : s.backbone.slice(1))));
      changed = true;
    }
    const target = frame.target_tip ? frame.target_tip.join(",") : "";
    if (target !== this.targetKey) {
      this.targetKey = target;
      if (frame.target_tip) this.target.position.set(...frame.target_tip);
      changed = true;
    }
    this.hasGhost = Boolean(ghost);
    this.hasTarget = Boolean(frame.target_tip);
    const show = $("show-ghost").checked;
    if (this.ghost.visible !== (show && this.hasGhost) || this.target.visible !== (show && this.hasTarget)) {
      this.ghost.visible = show && this.hasGhost;
      this.target.visible = show && this.hasTarget;
      changed = true;
    }
    if (changed) this.dirty = true;
  }
}

function softwareRenderer(renderer) {
  const gl = renderer.getContext();
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  const name = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)) : "";
  return /swiftshader|llvmpipe|software/i.test(name);
}

function setLine(line, points) {
  const flat = new Float32Array(points.flat());
  const attribute = line.geometry.getAttribute("position");
  if (attribute && attribute.array.length === flat.length) {
    attribute.array.set(flat);
    attribute.needsUpdate = true;
  } else {
    line.geometry.setAttribute("position", new THREE.BufferAttribute(flat, 3));
  }
  line.geometry.computeBoundingSphere();
}

const view = new RobotView($("scene"));

// --- controls ---------------------------------------------------------------------------------------

const STEP_UNITS = { translate: ["mm", MM], tilt: ["deg", 180 / Math.PI], actuator: ["mm", MM] };

function showStep() {
  const frame = state.frame;
  const [unit, scale] = STEP_UNITS[state.mode];
  setText($("step-unit"), unit);
  const limits = state.description ? state.description.step_limits[state.mode] : null;
  if (limits) {
    $("step").min = (limits[0] * scale).toFixed(1);
    $("step").max = (limits[1] * scale).toFixed(1);
    $("step").step = state.mode === "actuator" ? "0.1" : "0.5";
  }
  if (frame) $("step").value = +(frame.session.steps[state.mode] * scale).toFixed(2);
  $("jog-pad").hidden = state.mode === "actuator";
  $("actuator-pad").hidden = state.mode !== "actuator";
  updateButtons();
}

function wire() {
  $("estop").addEventListener("click", estop);
  document.addEventListener("keydown", (event) => {
    if (event.code === "Space" || event.key === " ") {
      event.preventDefault();
      estop(event);
      return;
    }
    const typing = event.target.closest && event.target.closest("input, select, textarea");
    if (typing || event.ctrlKey || event.metaKey || event.altKey || !state.driving) return;
    const axis = { d: "+x", a: "-x", w: "+y", s: "-y", r: "+z", f: "-z" }[event.key];
    if (axis && state.mode === "translate" && state.frame && state.frame.session.active) run("jog", { axis });
  });
  $("take-control").addEventListener("click", () => { state.wantControl = true; send({ type: "take" }); });
  $("release-control").addEventListener("click", () => { state.wantControl = false; send({ type: "release" }); });
  for (const button of document.querySelectorAll("[data-op]")) {
    button.addEventListener("click", () => {
      const args = button.dataset.method ? { method: button.dataset.method } : {};
      // Declaring this pose home is only right when the robot is straight at home_position
      // (the sim is, and needs no question; the server refuses it on a robot without the answer).
      if (args.method === "current" && !(state.description && state.description.simulated) &&
          !window.confirm("Declare this pose home? Only if the robot is straight with every actuator at home_position.")) {
        return;
      }
      if (args.method === "current") args.straight = true;
      run(button.dataset.op, args);
    });
  }
  for (const button of document.querySelectorAll(".jog")) {
    button.addEventListener("click", () => run("jog", { axis: button.dataset.axis }));
  }
  for (const radio of document.querySelectorAll("input[name=mode]")) {
    radio.addEventListener("change", async () => {
      state.mode = radio.value;
      showStep();
      if (state.driving) await run("jog_settings", { mode: state.mode });
    });
  }
  $("step").addEventListener("change", () => {
    const [, scale] = STEP_UNITS[state.mode];
    run("jog_settings", { mode: state.mode, step: Number($("step").value) / scale });
  });
  $("speed").addEventListener("input", () => setText($("speed-value"), `${$("speed").value} %`));
  $("speed").addEventListener("change", () => run("jog_settings", { speed: Number($("speed").value) / 100 }));
  $("actuator").addEventListener("change", () => run("jog_settings", { actuator: Number($("actuator").value) }));
  $("move").addEventListener("click", () => {
    const position = ["x", "y", "z"].map((a) => Number($(`move-${a}`).value) / MM);
    run("move", { position });
  });
  $("move-here").addEventListener("click", () => {
    const tip = state.frame && state.frame.shape && state.frame.shape.tip;
    if (tip) ["x", "y", "z"].forEach((a, i) => { $(`move-${a}`).value = mm(tip[i]); });
  });
  $("params-read").addEventListener("click", readParams);
  $("params-save").addEventListener("click", () => run("params_save", { controller: Number($("param-controller").value) }));
  $("param-filter").addEventListener("input", filterParams);
  $("record-start").addEventListener("click", () => run("record_start"));
  $("record-stop").addEventListener("click", async () => {
    if (await run("record_stop")) await showRecording();
  });
  for (const id of ["show-tendons", "show-disks", "show-ghost"]) $(id).addEventListener("change", () => view.applyToggles());
  $("show-workspace").addEventListener("change", () => view.showWorkspace());
  $("reset-view").addEventListener("click", () => view.resetView());
}

async function readParams() {
  const controller = Number($("param-controller").value);
  showResult(`reading the parameters of controller ${controller}…`);
  const result = await run("params_list", { controller });
  if (!result) return;
  showResult(`${result.data.length} parameters of controller ${controller}`);
  const tbody = $("params").tBodies[0];
  tbody.replaceChildren(...result.data.map((p) => {
    const row = document.createElement("tr");
    row.dataset.name = p.name;
    const name = document.createElement("td"); name.textContent = p.name;
    const value = document.createElement("td"); value.className = "num value"; value.textContent = String(p.value);
    const edit = document.createElement("td");
    const input = document.createElement("input");
    input.type = "text"; input.value = String(p.value); input.className = "param-input";
    const set = document.createElement("button");
    set.type = "button"; set.textContent = "Set"; set.className = "drive param-set";
    set.disabled = !state.driving;
    const outcome = document.createElement("td"); outcome.className = "result";
    set.addEventListener("click", async () => {
      try {
        const answer = await command("param_set", { controller, name: p.name, value: input.value });
        value.textContent = String(answer.data.value);
        input.value = String(answer.data.value);
        outcome.textContent = "kept (in RAM until saved)";
        outcome.classList.remove("error");
      } catch (error) {
        outcome.textContent = error.message;
        outcome.classList.add("error");
      }
    });
    edit.append(input, " ", set);
    row.append(name, value, edit, outcome);
    return row;
  }));
  filterParams();
}

function filterParams() {
  const text = $("param-filter").value.trim().toUpperCase();
  for (const row of $("params").tBodies[0].rows) row.hidden = text !== "" && !row.dataset.name.includes(text);
}

async function showRecording() {
  const result = await run("recording");
  if (!result) return;
  const r = result.data.rmse;
  const cells = ["x", "y", "z"].filter((a) => a in r).map((a) => `<td class="num">${(r[a] * MM).toFixed(2)}</td>`).join("");
  const heads = ["x", "y", "z"].filter((a) => a in r).map((a) => `<th>${a}</th>`).join("");
  $("record-result").innerHTML = `<table><thead><tr><th>RMSE (seed Eq. 8), mm</th>${heads}<th>total</th><th>n</th></tr></thead>` +
    `<tbody><tr><td>${result.data.path.split("/").pop()}</td>${cells}<td class="num">${(r.total * MM).toFixed(2)}</td>` +
    `<td class="num">${r.n}</td></tr></tbody></table>`;
  $("record-plot").src = `/api/recording/plot.png?v=${Date.now()}`;
  $("record-plot").hidden = false;
}

wire();
updateControl();
showStep();
connect();
