/* The page: the scenario picker, the controls (from the module's variable table, clamped to
 * its declared bounds), the waveforms, the PV loop, the beat table, the CSV download. The
 * model runs in worker.js; window.hemofmu is the page's API (the browser test drives it). */
"use strict";
const SPAN = 5;  // s of waveform on screen
const worker = new Worker("worker.js");
const waiting = new Map();
let nextId = 1;
const state = { names: [], units: [], controls: [], indices: [], beat: null, time: 0,
  running: true, frames: [], window: new Window(SPAN), loop: new Window(2), rate: null };
const $ = (id) => document.getElementById(id);

function ask(type, fields = {}) {
  const id = nextId++;
  return new Promise((resolve, reject) => {
    waiting.set(id, { resolve, reject });
    worker.postMessage({ id, type, ...fields });
  });
}

function report(text) { $("status").textContent = text; }

worker.onmessage = ({ data }) => {
  if (data.id) {
    const { resolve, reject } = waiting.get(data.id);
    waiting.delete(data.id);
    if (data.ok) resolve(data); else reject(new Error(data.error));
  } else if (data.type === "samples") {
    state.window.add(data.t, data.rows);
    state.loop.add(data.t, data.rows);
    const wall = performance.now();
    const last = data.t[data.t.length - 1];
    if (state.rate && wall > state.rate.wall + 1000) {
      $("rate").textContent = ((last - state.rate.sim) * 1000 / (wall - state.rate.wall)).toFixed(1);
      state.rate = { wall, sim: last };
    } else if (!state.rate) state.rate = { wall, sim: last };
    state.time = last;
  } else if (data.type === "beat") {
    state.beat = data.beat;
    state.beatShown = false;  // the table is redrawn at the next animation frame
  } else if (data.type === "failed") {
    state.running = false;
    state.failed = true;
    $("toggle").textContent = "Run";
    report(`The model stopped at ${data.time.toFixed(3)} s: ${data.error}. ` +
      "Press Run to start the scenario again from 0 s.");
  }
};

function column(name) { return state.names.indexOf(name); }
function unitOf(name) { return state.units[column(name)] || ""; }

function buildPanels(scenario) {
  const root = $("panels");
  root.replaceChildren();
  for (const figure of Object.values(scenario.panels)) {
    for (const [label, symbols] of Object.entries(figure)) {
      const present = symbols.filter((s) => column(s) >= 0);
      const box = document.createElement("div");
      box.className = "panel";
      const heading = document.createElement("h3");
      heading.textContent = label;
      const legend = document.createElement("div");
      legend.className = "legend";
      present.forEach((s, k) => {
        const item = document.createElement("span");
        item.style.color = COLOURS[k % COLOURS.length];
        item.textContent = `— ${s}`;
        legend.append(item);
      });
      const canvas = document.createElement("canvas");
      canvas.width = 640; canvas.height = 120;
      canvas.setAttribute("role", "img");
      canvas.setAttribute("aria-label", `${label}: ${present.join(", ")} against time`);
      canvas.dataset.columns = present.map(column).join(",");
      canvas.dataset.unit = unitOf(present[0]);
      box.append(heading, legend, canvas);
      root.append(box);
    }
  }
}

/** Check a control's value against its declared bounds: [value to use, problem or ""]. */
function clamp(control, raw) {
  const value = Number(raw);
  if (raw === "" || !Number.isFinite(value)) return [null, `${control.name}: "${raw}" is not a number`];
  const beyond = (limit, side) =>
    [limit, `${control.name} = ${value} is ${side} its limit ${limit} ${control.unit}: set to ${limit}`];
  if (control.max !== null && value > control.max) return beyond(control.max, "above");
  if (control.min !== null && value < control.min) return beyond(control.min, "below");
  if (control.positive && !(value > 0)) return [null, `${control.name} must be above 0 ${control.unit}`];
  return [value, ""];
}

function sliderRange(control) {
  const low = control.min !== null ? control.min : Math.min(0, 2 * control.value);
  const high = control.max !== null ? control.max : Math.max(1, 2 * Math.abs(control.value));
  return [low, high];
}

async function changeSetting(control, raw, inputs) {
  const [value, problem] = clamp(control, raw);
  if (value === null) {
    report(problem);
    inputs.forEach((input) => { input.value = control.value; });
    return;
  }
  try {
    const answer = await ask("set", { name: control.name, value });
    control.value = answer.value;
    if (answer.restarted) { state.window.clear(); state.loop.clear(); }
    const restarted = `${control.name} = ${value} ${control.unit}: the run restarted from 0 s`;
    report(problem || (answer.restarted ? restarted : ""));
  } catch (error) {
    report(`${control.name} = ${value} not taken: ${error.message}`);
  }
  inputs.forEach((input) => { input.value = control.value; });
}

function buildSettings() {
  const root = $("settings");
  root.replaceChildren();
  for (const control of state.controls) {
    const box = document.createElement("div");
    box.className = "setting";
    const label = document.createElement("label");
    label.htmlFor = `set-${control.name}`;
    label.textContent = control.name + (control.unit ? `, ${control.unit}` : "") +
      (control.restart ? " (restarts)" : "");
    label.title = control.description;
    const slider = document.createElement("input");
    const [low, high] = sliderRange(control);
    Object.assign(slider, { type: "range", min: low, max: high, step: "any",
      value: control.value });
    slider.setAttribute("aria-label", `${control.name} slider`);
    const number = document.createElement("input");
    Object.assign(number, { type: "number", id: `set-${control.name}`, value: control.value,
      step: "any" });
    if (control.min !== null) number.min = control.min;
    if (control.max !== null) number.max = control.max;
    const inputs = [slider, number];
    slider.addEventListener("change", () => changeSetting(control, slider.value, inputs));
    number.addEventListener("change", () => changeSetting(control, number.value, inputs));
    box.append(label, slider, " ", number);
    root.append(box);
  }
}

function showBeat() {
  const body = $("indices").tBodies[0];
  body.replaceChildren();
  const values = state.beat ? state.beat.values : {};
  const rows = state.indices.map((r) => [r.label,
    values[r.key] === undefined ? "–" : format(r, values[r.key]), r.unit === "1" ? "" : r.unit]);
  if (state.beat) {
    for (const name of state.scenario.beat_outputs) {
      const row = state.window.rows[state.window.rows.length - 1];
      if (row && column(name) >= 0) {
        rows.push([`${name} (last pump beat)`, row[column(name)].toPrecision(4), unitOf(name)]);
      }
    }
  }
  for (const cells of rows) {
    const tr = body.insertRow();
    cells.forEach((text, k) => {
      const td = tr.insertCell();
      td.textContent = text;
      if (k === 1) td.className = "value";
    });
  }
}

async function load(name) {
  await ask("pause");
  const answer = await ask("load", { scenario: name });
  Object.assign(state, { names: answer.names, units: answer.units, controls: answer.controls,
    indices: answer.indices, scenario: answer.scenario, beat: null, rate: null, failed: false });
  state.window.clear(); state.loop.clear();
  $("description").textContent = answer.scenario.description +
    (answer.scenario.events.length ? " Timed events: " + answer.scenario.events
      .map((e) => `${e.name} = ${e.value} at ${e.time} s`).join("; ") + "." : "");
  buildPanels(answer.scenario);
  buildSettings();
  showBeat();
  report("");
  if (state.running) await ask("run", { speed: speedValue() });
  return answer;
}

function speedValue() { const v = $("speed").value; return v === "fast" ? null : Number(v); }

function frame() {
  const began = performance.now();
  for (const canvas of document.querySelectorAll("#panels canvas")) {
    drawStrip(canvas, state.window, canvas.dataset.columns.split(",").map(Number), canvas.dataset.unit);
  }
  const [x, y] = state.scenario ? state.scenario.pv_loop : [];
  if (column(x) >= 0 && column(y) >= 0) drawLoop($("pv"), state.loop, column(x), column(y), [unitOf(x), unitOf(y)]);
  $("time").textContent = state.time.toFixed(2);
  if (!state.beatShown) { showBeat(); state.beatShown = true; }
  state.frames.push(performance.now() - began);
  if (state.frames.length > 120) state.frames.shift();
  if (state.frames.length % 30 === 0) $("frame").textContent = frameTime().toFixed(2);
  requestAnimationFrame(frame);
}

function frameTime() { return state.frames.reduce((a, b) => a + b, 0) / Math.max(1, state.frames.length); }

function download(text, name) {
  const link = document.createElement("a");
  link.href = URL.createObjectURL(new Blob([text], { type: "text/csv" }));
  link.download = name;
  link.click();
  URL.revokeObjectURL(link.href);
}

async function main() {
  const site = await (await fetch("site.json")).json();
  const picker = $("scenario");
  for (const s of site.scenarios) picker.add(new Option(s.name, s.name));
  picker.addEventListener("change", () => load(picker.value).catch((e) => report(e.message)));
  $("speed").addEventListener("change", () => { if (state.running) ask("run", { speed: speedValue() }); });
  $("toggle").addEventListener("click", async () => {
    state.running = !state.running;
    $("toggle").textContent = state.running ? "Pause" : "Run";
    if (state.failed) await load(picker.value);  // a failed instance starts again from 0 s
    else await ask(state.running ? "run" : "pause", { speed: speedValue() });
  });
  $("download").addEventListener("click", async () => {
    const { text, name } = await ask("csv");
    download(text, name);
  });
  await load(picker.value);
  requestAnimationFrame(frame);
}

/** The page's API (used by the browser test): scenario, settings and runs, by name. */
window.hemofmu = {
  ready: null,
  load: (name) => { $("scenario").value = name; return load(name); },
  pause: async () => { state.running = false; $("toggle").textContent = "Run"; await ask("pause"); },
  run: async (speed) => {
    if (speed !== undefined) $("speed").value = speed;
    state.running = true;
    $("toggle").textContent = "Pause";
    await ask("run", { speed: speedValue() });
  },
  simulate: (duration, interval, names) => ask("simulate", { duration, interval, names }),
  csv: () => ask("csv"),
  beat: () => state.beat,
  scenario: () => (state.scenario ? state.scenario.name : null),
  status: () => $("status").textContent,
  time: () => state.time,
  frameTime,
};
window.hemofmu.ready = main().catch((error) => report(`The page could not start: ${error.message}`));
