/* Run a scenario of a page's folder in node, headless, and time it (benchmarks/bench_web.py).
 *
 *   node node_runner.js DIR SCENARIO DURATION INTERVAL REPEATS
 *
 * DIR is what `hemofmu web` wrote (site.json, modules/); the scenario runs through the same
 * API as the page (model.js), REPEATS times from t = 0 s (restarted) for DURATION s in
 * communication steps of INTERVAL s (0: one step). Prints JSON: the wall seconds of the
 * stepping alone in each repeat (instantiation and initialization excluded; the first
 * includes V8's compilation of the WebAssembly functions on their first call), and the
 * solver's counters at the end of the last.
 */
"use strict";
const fs = require("fs");
const path = require("path");
const { HemoModel, ScenarioRun } = require("./model.js");

async function main([folder, name, duration, interval, repeats = "1"]) {
  const site = JSON.parse(fs.readFileSync(path.join(folder, "site.json"), "utf8"));
  const scenario = site.scenarios.find((s) => s.name === name);
  if (!scenario) throw new Error(`${name}: no such scenario in ${folder}/site.json`);
  const modules = path.resolve(folder, "modules");
  const table = JSON.parse(fs.readFileSync(path.join(modules, `${scenario.module}.json`), "utf8"));
  const model = await HemoModel.create(require(path.join(modules, `${scenario.module}.js`)), table);
  const run = new ScenarioRun(model, scenario);
  const [stop, step] = [Number(duration), Number(interval)];
  const count = step > 0 ? Math.round(stop / step) : 1;
  const walls = [];
  for (let r = 0; r < Number(repeats); r++) {
    run.start({}, r === 0);
    const began = process.hrtime.bigint();
    for (let k = 1; k <= count; k++) run.advanceTo(k === count ? stop : k * step);
    walls.push(Number(process.hrtime.bigint() - began) / 1e9);
  }
  const counters = ["solver.steps", "solver.newton_iterations"];
  const values = model.getMany(counters);
  console.log(JSON.stringify({ walls, simulated: model.time,
    values: Object.fromEntries(counters.map((c, k) => [c, values[k]])) }));
}

main(process.argv.slice(2)).catch((error) => { console.error(error.message); process.exit(1); });
