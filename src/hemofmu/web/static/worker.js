/* The page's Web Worker: it owns the model and steps it, so the controls stay responsive.
 *
 * Messages in: {id, type, ...} with type load, set, run, pause, simulate, csv; each is
 * answered by {id, ok, ...} or {id, ok: false, error}. Unasked: {type: "samples"} (time and
 * rows since the last), {type: "beat"} (a completed beat's indices), {type: "failed"}.
 */
"use strict";
importScripts("model.js", "indices.js");

const SAMPLE = 0.005;  // s between recorded samples (the waveforms' and the indices' grid)
const BUDGET = 12;     // ms of stepping before the worker posts and yields
const FAST_BUDGET = 30;  // the same as fast as it goes (a yield costs at least 4 ms of timer)
const KEPT = 60000;    // samples kept for the CSV: the last 300 s (memory stays bounded)
let site = null;
let tables = {};
let models = {};       // one instance per module, reused by the scenarios on it
let run = null;        // {scenario, model, scenarioRun, names, beats, changes}
let speed = 1;         // times real time; Infinity: as fast as it goes
let running = false;
let clock = null;      // {wall (ms), sim (s)} when the pace was last set
let recorded = { t: [], rows: [] };
let pending = { t: [], rows: [] };

async function table(identifier) {
  if (!tables[identifier]) {
    tables[identifier] = await (await fetch(`modules/${identifier}.json`)).json();
    importScripts(`modules/${identifier}.js`);
  }
  return tables[identifier];
}

async function load({ scenario: name, changes = {} }) {
  if (!site) site = await (await fetch("site.json")).json();
  const scenario = site.scenarios.find((s) => s.name === name);
  if (!scenario) throw new Error(`${name}: no such scenario on this page`);
  const t = await table(scenario.module);
  let model = models[scenario.module];
  const first = !model;
  if (first) model = models[scenario.module] = await HemoModel.create(self[scenario.module], t);
  const scenarioRun = new ScenarioRun(model, scenario);
  scenarioRun.start(changes, first);
  const plotted = Object.values(scenario.panels).flatMap((p) => Object.values(p).flat());
  const names = [...new Set([site.heart_phase, ...plotted, ...scenario.pv_loop,
    ...site.indices.flatMap((r) => r.signals), ...scenario.beat_outputs])]
    .filter((n) => model.byName.has(n));
  const beats = new BeatIndices(site.indices, names, site.heart_phase);
  run = { scenario, model, scenarioRun, names, beats, changes: { ...changes } };
  recorded = { t: [], rows: [] };
  pending = { t: [], rows: [] };
  record();
  clock = null;
  const controls = scenario.controls.map((c) => model.variable(c)).map((v) => ({
    name: v.name, unit: v.unit, description: v.description, min: v.min, max: v.max,
    positive: v.positive, restart: v.variability === "fixed",
    value: model.get(v.name) }));
  return { scenario, names, units: names.map((n) => model.unit(n)), controls,
    indices: run.beats.records };
}

function record() {
  const row = run.model.getMany(run.names);  // a Float64Array of its own
  const time = run.model.time;
  recorded.t.push(time); recorded.rows.push(row);
  if (recorded.t.length > KEPT * 1.1) {
    recorded.t.splice(0, recorded.t.length - KEPT);
    recorded.rows.splice(0, recorded.rows.length - KEPT);
  }
  pending.t.push(time); pending.rows.push(row);
  const beat = run.beats.add(time, row);
  if (beat) postMessage({ type: "beat", beat });
}

/** Step to the next sample: the next point of the SAMPLE grid or, if sooner, the beat's end
 * (so that a beat's indices run over exactly one beat, as the Python side's do). */
function stepSample() {
  const grid = (Math.floor(run.model.time / SAMPLE + 1e-6) + 1) * SAMPLE;
  const beatEnd = run.scenarioRun.nextBeatEnd();
  run.scenarioRun.advanceTo(beatEnd < grid - 1e-9 ? beatEnd : grid);
  record();
}

function set({ name, value }) {
  const variable = run.model.variable(name);
  if (variable.variability === "fixed") {
    // not tunable in the FMU: the instance restarts from t = 0 s with the new value
    const changes = { ...run.changes, [name]: value };
    run.scenarioRun.start(changes);
    run.changes = changes;
    run.beats.reset();
    recorded = { t: [], rows: [] };
    pending = { t: [], rows: [] };
    record();
    clock = null;
    return { restarted: true, value: run.model.get(name) };
  }
  run.model.set(name, value);
  run.changes[name] = value;
  return { restarted: false, value: run.model.get(name) };
}

function flush() {
  if (pending.t.length) postMessage({ type: "samples", t: pending.t, rows: pending.rows });
  pending = { t: [], rows: [] };
}

function tick() {
  if (!running || !run) return;
  const began = performance.now();
  if (!clock) clock = { wall: began, sim: run.model.time };
  const target = Number.isFinite(speed) ? clock.sim + speed * (began - clock.wall) / 1000 : Infinity;
  try {
    const budget = Number.isFinite(speed) ? BUDGET : FAST_BUDGET;
    while (run.model.time + SAMPLE <= target + 1e-9 && performance.now() - began < budget) {
      stepSample();
    }
  } catch (error) {
    running = false;
    flush();
    postMessage({ type: "failed", error: error.message, time: run.model.time });
    return;
  }
  flush();
  setTimeout(tick, Number.isFinite(speed) ? 15 : 0);
}

/** Simulate `duration` s from now on a grid of `interval` s; rows of `names` (the test API). */
function simulate({ duration, interval = SAMPLE, names }) {
  const model = run.model;
  const wanted = names || run.names;
  const start = model.time;
  const count = Math.round(duration / interval);
  const t = [start];
  const rows = [Array.from(model.getMany(wanted))];
  const began = performance.now();
  for (let k = 1; k <= count; k++) {
    run.scenarioRun.advanceTo(start + k * interval);
    t.push(model.time);
    rows.push(Array.from(model.getMany(wanted)));
  }
  return { t, rows, names: wanted, seconds: (performance.now() - began) / 1000 };
}

function csv() {
  const header = ["time", ...run.names].join(",");
  const lines = recorded.t.map((t, k) => [t, ...recorded.rows[k]].join(","));
  return { text: [header, ...lines].join("\n") + "\n", name: `${run.scenario.name}.csv` };
}

const HANDLERS = {
  load,
  set,
  simulate,
  csv,
  run: (message) => {
    speed = message.speed === null ? Infinity : message.speed;
    clock = null;
    if (!running) { running = true; setTimeout(tick, 0); }
    return { running };
  },
  pause: () => { running = false; flush(); return { running }; },
};

onmessage = async ({ data }) => {
  try {
    const answer = await HANDLERS[data.type](data);
    postMessage({ id: data.id, ok: true, ...answer });
  } catch (error) {
    postMessage({ id: data.id, ok: false, error: error.message });
  }
};
