/* hemofmu's JavaScript API over one WebAssembly module (hemofmu web; hm_web.c is the C side).
 *
 * Every name, value reference, unit and bound comes from the module's variable table
 * (modules/IDENTIFIER.json, rendered from the FMU's table); nothing of the model is written
 * here. HemoModel: instantiate, start, set and get by name (with the unit checked when one is
 * given), step to a time, save and restore the state. ScenarioRun: a scenario from site.json
 * (its parameter values and its timed events, applied exactly at their times; the time of
 * the next beat end).
 */
"use strict";
(function (root) {
  const WARNING = 1;  // fmi2Warning: worse statuses are failures

  class ModelError extends Error {}

  class HemoModel {
    /** A new instance of a module's factory (modules/IDENTIFIER.js) with its table. */
    static async create(factory, table) {
      return new HemoModel(await factory(), table);
    }

    constructor(module, table) {
      this.m = module;
      this.table = table;
      this.byName = new Map(table.variables.map((v) => [v.name, v]));
      this.handle = module._hm_web_new();
      if (!this.handle) throw new ModelError(`${table.identifier}: fmi2Instantiate failed`);
      this.time = 0;
      this.buffers = new Map();
      this.byArray = new WeakMap();
    }

    /** The table's record of a variable; an unknown name is an error naming it. */
    variable(name) {
      const record = this.byName.get(name);
      if (!record) throw new ModelError(`${name}: no such variable in ${this.table.identifier}`);
      return record;
    }

    unit(name) { return this.variable(name).unit; }

    check(status, what) {
      if (status <= WARNING) return;
      const text = this.m.UTF8ToString(this.m._hm_web_message(this.handle));
      this.m._hm_web_clear_message(this.handle);
      throw new ModelError(`${what}: ${text || "FMI status " + status}`);
    }

    /** Heap arrays of value references and values for a list of names, kept per list (and
     * found without joining the names when the same array comes again). */
    buffer(names) {
      let found = this.byArray.get(names);
      if (found) return found;
      const key = names.join("\n");
      found = this.buffers.get(key);
      if (!found) {
        const n = names.length;
        found = { n, vrs: this.m._malloc(4 * n), values: this.m._malloc(8 * n) };
        names.forEach((name, k) => { this.m.HEAPU32[(found.vrs >> 2) + k] = this.variable(name).vr; });
        this.buffers.set(key, found);
      }
      this.byArray.set(names, found);
      return found;
    }

    /** Set one value (its unit, if given, must be the table's). */
    set(name, value, unit) {
      this.setMany({ [name]: value }, unit === undefined ? undefined : { [name]: unit });
    }

    /** Set several values in one fmi2SetReal: the model's constraints see them as a whole. */
    setMany(values, units = {}) {
      const names = Object.keys(values);
      if (!names.length) return;
      for (const name of names) {
        const declared = this.unit(name);
        if (units[name] !== undefined && units[name] !== declared) {
          throw new ModelError(`${name}: unit ${units[name]} given, the model's is ${declared || "1"}`);
        }
      }
      const b = this.buffer(names);
      names.forEach((name, k) => { this.m.HEAPF64[(b.values >> 3) + k] = Number(values[name]); });
      this.check(this.m._hm_web_set_many(this.handle, b.vrs, b.n, b.values), `set ${names.join(", ")}`);
    }

    get(name) { return this.getMany([name])[0]; }

    /** Current values of `names` (a new Float64Array). */
    getMany(names) {
      const b = this.buffer(names);
      this.check(this.m._hm_web_get_many(this.handle, b.vrs, b.n, b.values), "get");
      return this.m.HEAPF64.slice(b.values >> 3, (b.values >> 3) + b.n);
    }

    /** Set `values` (by name) and initialize at t0 (s). */
    start(values = {}, t0 = 0) {
      this.setMany(values);
      this.check(this.m._hm_web_start(this.handle, t0), "initialize");
      this.time = t0;
    }

    /** fmi2Reset, then start again from `values` (fixed parameters may change here). */
    restart(values = {}, t0 = 0) {
      this.check(this.m._hm_web_reset(this.handle), "reset");
      this.start(values, t0);
    }

    /** One communication step from the current time to t (s). */
    stepTo(t) {
      const h = t - this.time;
      if (!(h > 0)) throw new ModelError(`step to ${t} s: not after the current time ${this.time} s`);
      this.check(this.m._hm_web_step(this.handle, this.time, h), `step to ${t} s`);
      this.time = t;
    }

    /** A copy of the instance's state (fmi2GetFMUstate); release it when done. */
    save() {
      const pointer = this.m._hm_web_save(this.handle);
      if (!pointer) this.check(3, "save the state");
      return { pointer, time: this.time };
    }

    restore(state) {
      this.check(this.m._hm_web_restore(this.handle, state.pointer), "restore the state");
      this.time = state.time;
    }

    release(state) { this.m._hm_web_free_state(this.handle, state.pointer); }

    free() {
      for (const b of this.buffers.values()) { this.m._free(b.vrs); this.m._free(b.values); }
      this.m._hm_web_free(this.handle);
    }
  }

  /** A scenario of site.json on a model: its values at start, its events at their times. */
  class ScenarioRun {
    constructor(model, scenario) {
      this.model = model;
      this.scenario = scenario;
      this.next = 0;
      this.clock = [scenario.heart_clock.phase, scenario.heart_clock.rate];
    }

    /** Initialize (restart after the first time) with the scenario's values, then `changes`. */
    start(changes = {}, first = false) {
      const values = { ...this.scenario.values, ...changes };
      if (first) this.model.start(values); else this.model.restart(values);
      this.next = 0;
    }

    /** Time (s) at which the heart's phase next passes a whole beat, from the phase state
     * and its derivative (scenario.heart_clock), as hemofmu.solve.run_loop finds it. */
    nextBeatEnd() {
      const [phase, rate] = this.model.getMany(this.clock);
      return this.model.time + (Math.floor(phase + 1e-9) + 1 - phase) / rate;
    }

    /** Step to t (s), landing on each timed event on the way and applying it there. */
    advanceTo(t) {
      const events = this.scenario.events;
      while (this.next < events.length && events[this.next].time <= t) {
        const event = events[this.next];
        if (event.time > this.model.time) this.model.stepTo(event.time);
        this.model.set(event.name, event.value);
        this.next += 1;
      }
      if (t > this.model.time) this.model.stepTo(t);
    }
  }

  const api = { HemoModel, ScenarioRun, ModelError };
  Object.assign(root, api);
  if (typeof module !== "undefined" && module.exports) module.exports = api;
})(typeof self !== "undefined" ? self : globalThis);
