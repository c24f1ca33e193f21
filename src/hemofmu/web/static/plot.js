/* Canvas drawing of the page: scrolling strips (a few lines each) and the PV loop.
 * No plotting library: a line per signal, the axis range from the data on screen. */
"use strict";
const COLOURS = ["#0b5cad", "#c2410c", "#15803d", "#7e22ce", "#b91c1c"];

/** The samples on screen: the last `span` s of time and columns, kept in plain arrays. */
class Window {
  constructor(span) { this.span = span; this.clear(); }
  clear() { this.t = []; this.rows = []; }
  add(times, rows) {
    for (let k = 0; k < times.length; k++) { this.t.push(times[k]); this.rows.push(rows[k]); }
    const first = this.t.length ? this.t[this.t.length - 1] - this.span : 0;
    let drop = 0;
    while (drop < this.t.length && this.t[drop] < first) drop++;
    if (drop > 0) { this.t.splice(0, drop); this.rows.splice(0, drop); }
  }
}

function range(rows, columns) {
  let low = Infinity, high = -Infinity;
  for (const row of rows) for (const c of columns) {
    const v = row[c];
    if (v < low) low = v;
    if (v > high) high = v;
  }
  if (!(high > low)) { low -= 1; high += 1; }
  const pad = 0.05 * (high - low);
  return [low - pad, high + pad];
}

function axes(ctx, width, height, low, high, label) {
  ctx.clearRect(0, 0, width, height);
  ctx.fillStyle = "#333";
  ctx.font = "11px system-ui, sans-serif";
  ctx.fillText(high.toPrecision(3), 2, 11);
  ctx.fillText(low.toPrecision(3), 2, height - 3);
  ctx.fillText(label, width - ctx.measureText(label).width - 4, 11);
}

/** One strip: the signals `columns` of `win` against time, the newest at the right. */
function drawStrip(canvas, win, columns, unit) {
  const ctx = canvas.getContext("2d");
  const { width, height } = canvas;
  const [low, high] = range(win.rows, columns);
  axes(ctx, width, height, low, high, unit);
  if (win.t.length < 2) return;
  const end = win.t[win.t.length - 1];
  const x = (t) => width * (1 - (end - t) / win.span);
  const y = (v) => height * (high - v) / (high - low);
  columns.forEach((c, k) => {
    ctx.strokeStyle = COLOURS[k % COLOURS.length];
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    win.t.forEach((t, i) => { const f = i ? "lineTo" : "moveTo"; ctx[f](x(t), y(win.rows[i][c])); });
    ctx.stroke();
  });
}

/** The loop of column `yc` against column `xc` over the samples of `win`. */
function drawLoop(canvas, win, xc, yc, labels) {
  const ctx = canvas.getContext("2d");
  const { width, height } = canvas;
  const [ylow, yhigh] = range(win.rows, [yc]);
  const [xlow, xhigh] = range(win.rows, [xc]);
  axes(ctx, width, height, ylow, yhigh, labels[1]);
  ctx.fillText(`${xlow.toPrecision(3)} … ${xhigh.toPrecision(3)} ${labels[0]}`, 40, height - 3);
  ctx.strokeStyle = COLOURS[0];
  ctx.lineWidth = 1.5;
  ctx.beginPath();
  win.rows.forEach((row, i) => {
    const px = width * (row[xc] - xlow) / (xhigh - xlow);
    const py = height * (yhigh - row[yc]) / (yhigh - ylow);
    ctx[i ? "lineTo" : "moveTo"](px, py);
  });
  ctx.stroke();
}
