// The contibot control panel: live arm, errors, controller buttons, plant status, last switch.
import { ArmView, drawErrors } from "./draw.js";
import { FoxgloveClient } from "./foxglove_client.js";

const WINDOW_S = 10;            // error plot span [s of sim time]
const $ = (id) => document.getElementById(id);

// Counters read by the browser test and the bench (frames: animation frames; draws: frames
// that drew a new scene; fps: animation frames over the last second).
const stats = { frames: 0, draws: 0, scenes: 0, fps: 0, connected: false, stamp: null, active: null };
window.contibotPanel = stats;

const state = { scene: null, fresh: false, history: [], paramName: null, active: null };

function say(text, level = 0) {
  const line = $("message");
  line.textContent = text;
  line.className = ["info", "warn", "error"][level] ?? "info";
}

function setActive(name) {
  state.active = name;
  stats.active = name;
  $("active").textContent = name || "?";
  for (const button of document.querySelectorAll("button[data-controller]")) {
    button.classList.toggle("active", button.dataset.controller === name);
  }
}

function onScene(scene) {
  stats.scenes++;
  stats.stamp = scene.stamp;
  const h = state.history;
  if (h.length && scene.stamp < h[h.length - 1].t) h.length = 0;   // the plant was reset
  if (scene.error) h.push({ t: scene.stamp, e: scene.error });
  while (h.length && h[0].t < scene.stamp - WINDOW_S) h.shift();
  state.scene = scene;
  state.fresh = true;
}

const fmt = (x, digits = 1) => (x === null || x === undefined ? "–" : Number(x).toFixed(digits));

function onStatus(s) {
  $("mode").textContent = s.mode;
  $("running").textContent = s.fault ? `fault: ${s.fault}` : s.paused ? "paused" : s.running ? "running" : "stopped";
  $("running").className = s.fault ? "error" : s.paused ? "warn" : "";
  $("rate").textContent = `${fmt(s.publish_rate_achieved)} / ${fmt(s.publish_rate_target)} Hz`;
  $("late").textContent = s.late_cycles;
  $("commands").textContent = `${s.refused_commands} / ${s.clamped_commands} / ${s.command_timeouts}`;
  $("latency").textContent = `${fmt(s.latency_p50 * 1e3, 2)} / ${fmt(s.latency_p99 * 1e3, 2)} ms`;
  $("simtime").textContent = `${fmt(s.sim_time, 2)} s`;
}

function onSwitch(s) {
  const stamp = s.header.stamp.sec + s.header.stamp.nsec * 1e-9;
  $("switch").textContent = s.previous ? `${s.previous} → ${s.active} (${s.reason})` : `${s.active} (${s.reason})`;
  $("switch-at").textContent = `${stamp.toFixed(3)} s`;
  $("gap").textContent = `${fmt(s.force_gap, 3)} N`;
  $("jump").textContent = `${fmt(s.force_jump, 3)} N`;
  $("blend").textContent = `${fmt(s.blend_time, 3)} s`;
}

function onParameters(params) {
  for (const p of params) {
    if (!p.name.endsWith("active_controller")) continue;
    if (!state.paramName) {
      state.paramName = p.name;
      client.subscribeParameters([p.name]);
    }
    setActive(p.value);
  }
}

async function call(service) {
  try {
    const answer = await client.callService(service, {});
    say(`${service}: ${answer.message}`, answer.success ? 0 : 1);
  } catch (err) {
    say(err.message, 2);
  }
}

function frame() {
  stats.frames++;
  if (state.fresh) {
    state.fresh = false;
    stats.draws++;
    const t = state.scene.stamp.toFixed(2);
    arm.draw(state.scene, `t = ${t} s   controller ${state.active ?? "?"}   (ghost: reference)`);
    drawErrors($("errors"), state.history, WINDOW_S);
  }
  requestAnimationFrame(frame);
}

let fpsMark = { t: performance.now(), frames: 0 };
setInterval(() => {
  const now = performance.now();
  stats.fps = (stats.frames - fpsMark.frames) / ((now - fpsMark.t) / 1000);
  fpsMark = { t: now, frames: stats.frames };
}, 1000);

async function wsUrl() {
  const asked = new URLSearchParams(location.search).get("ws");
  if (asked) return asked;
  const config = await (await fetch("config.json")).json();
  return `ws://${location.hostname}:${config.ws_port}`;
}

const arm = new ArmView($("arm"));
arm.draw(null, "");
const client = new FoxgloveClient(await wsUrl(), {
  onOpen: () => {
    stats.connected = true;
    $("connection").textContent = "connected";
    $("connection").className = "";
    client.getParameters([]);
  },
  onClose: () => {
    stats.connected = false;
    state.paramName = null;
    $("connection").textContent = "disconnected: retrying";
    $("connection").className = "error";
  },
  onParameters,
  onStatus: (level, message) => say(message, level),
});
client.subscribe("panel/scene", onScene);
client.subscribe("status", onStatus);
client.subscribe("controller_switch", onSwitch);
client.subscribe("active_controller", (msg) => setActive(msg.data));

for (const button of document.querySelectorAll("button[data-controller]")) {
  button.addEventListener("click", () => {
    if (!state.paramName) {
      say("the bridge has not named the active_controller parameter yet", 1);
      return;
    }
    say(`asking for ${button.dataset.controller}`);
    client.setParameter(state.paramName, button.dataset.controller);
  });
}
for (const button of document.querySelectorAll("button[data-service]")) {
  button.addEventListener("click", () => call(button.dataset.service));
}
requestAnimationFrame(frame);
