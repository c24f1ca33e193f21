/* Per-beat indices from the index catalogue's records (site.json "indices", rendered from
 * hemofmu.solve.catalogue): a smooth statistic is factor * (integral over the beat of the
 * signals' sum, or of 1 without signals) / T^power, as the record's (factor, power) says;
 * the others are named (maximum, minimum, ejection fraction). Beats are found as the
 * Python side finds them: where the heart's phase (site.json "heart_phase") passes a whole
 * number.
 */
"use strict";
(function (root) {
  function trapezoid(t, v) {
    let sum = 0;
    for (let k = 1; k < t.length; k++) sum += 0.5 * (v[k] + v[k - 1]) * (t[k] - t[k - 1]);
    return sum;
  }

  const NAMED = {
    maximum: (v) => Math.max(...v),
    minimum: (v) => Math.min(...v),
    "ejection fraction": (v) => (Math.max(...v) - Math.min(...v)) / Math.max(...v),
  };

  /** The statistic of one record over one beat: t (s) and the record's signals' samples. */
  function statistic(record, t, signals) {
    if (record.integral) {
      const [factor, power] = record.integral;
      const period = t[t.length - 1] - t[0];
      const summed = t.map((_, k) => signals.reduce((s, v) => s + v[k], 0));
      const integral = signals.length ? trapezoid(t, summed) : period;
      return factor * integral / period ** power;
    }
    const named = NAMED[record.statistic];
    if (!named) throw new Error(`${record.key}: the page has no statistic ${record.statistic}`);
    return named(signals[0]);
  }

  /** A record's value as the catalogue formats it (".2f", ".1e", ".3g"). */
  function format(record, value) {
    const match = /^\.(\d+)([feg])$/.exec(record.format);
    if (!Number.isFinite(value) || !match) return String(value);
    const digits = Number(match[1]);
    if (match[2] === "f") return value.toFixed(digits);
    if (match[2] === "e") return value.toExponential(digits);
    return value.toPrecision(digits);
  }

  /** Collects samples and, at each beat's end, the indices of the beat just completed. */
  class BeatIndices {
    constructor(records, names, phase) {
      this.records = records.filter((r) => r.signals.every((s) => names.includes(s)));
      this.columns = this.records.map((r) => r.signals.map((s) => names.indexOf(s)));
      this.phase = names.indexOf(phase);
      this.reset();
    }

    reset() { this.t = []; this.rows = []; this.beat = null; }

    /** Add one sample (time, row of values); returns a finished beat or null. */
    add(time, row) {
      const whole = Math.floor(row[this.phase] + 1e-9);
      let finished = null;
      if (this.beat !== null && whole > this.beat && this.t.length > 1) {
        this.t.push(time); this.rows.push(row);
        finished = this.indices();
        this.t = []; this.rows = [];
      }
      if (this.beat === null || whole > this.beat) this.beat = whole;
      this.t.push(time); this.rows.push(row);
      return finished;
    }

    indices() {
      const values = {};
      this.records.forEach((record, k) => {
        const signals = this.columns[k].map((c) => this.rows.map((row) => row[c]));
        values[record.key] = statistic(record, this.t, signals);
      });
      return { start: this.t[0], end: this.t[this.t.length - 1], values };
    }
  }

  const api = { BeatIndices, statistic, format };
  Object.assign(root, api);
  if (typeof module !== "undefined" && module.exports) module.exports = api;
})(typeof self !== "undefined" ? self : globalThis);
