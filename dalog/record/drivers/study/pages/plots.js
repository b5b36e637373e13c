// The console's plots, drawn on a canvas after every turn: lines of values over turns.
"use strict";

const Plots = (() => {
  const COLOURS = {nod: "#2a9d8f", shake: "#e76f51", none: "#6c757d", nee: "#c1121f",
                   yes: "#2a9d8f", no: "#e76f51", yo: "#3d5a80", ne: "#e9a03b", ka: "#9b5de5"};
  const PALETTE = ["#3d5a80", "#e9a03b", "#9b5de5", "#2a9d8f", "#e76f51", "#6c757d"];

  // series: {name: [[x, y], ...]}; opts: {yMin, yMax, xMax, yLabel, marks: [[x, colour]]}
  function lines(canvas, series, opts) {
    const ctx = canvas.getContext("2d");
    const W = canvas.width, H = canvas.height;
    const L = 78, R = 110, T = 12, B = 34;
    ctx.clearRect(0, 0, W, H);
    ctx.font = "14px sans-serif";
    const xMax = Math.max(opts.xMax || 1, 1);
    let yMin = opts.yMin, yMax = opts.yMax;
    if (yMin === undefined || yMax === undefined) {
      const ys = Object.values(series).flat().map((p) => p[1]);
      yMin = Math.min(-1, ...ys); yMax = Math.max(1, ...ys);
    }
    const x = (v) => L + (W - L - R) * (v / xMax);
    const y = (v) => T + (H - T - B) * (1 - (v - yMin) / (yMax - yMin || 1));
    ctx.strokeStyle = "#b7c4d1"; ctx.fillStyle = "#1d2b3a"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(L, T); ctx.lineTo(L, H - B); ctx.lineTo(W - R, H - B); ctx.stroke();
    let ticks = opts.yTicks;
    if (!ticks) {  // whole numbers (the walk counts utterances)
      const every = Math.max(1, Math.ceil((yMax - yMin) / 6));
      ticks = [];
      for (let v = Math.ceil(yMin / every) * every; v <= yMax; v += every) ticks.push(v);
    }
    ctx.textAlign = "right";
    for (const v of ticks) {
      ctx.fillStyle = "#1d2b3a";
      ctx.fillText(String(Math.round(v * 100) / 100), L - 8, y(v) + 5);
      ctx.strokeStyle = "#eef2f6"; ctx.beginPath(); ctx.moveTo(L, y(v)); ctx.lineTo(W - R, y(v)); ctx.stroke();
    }
    ctx.textAlign = "center";
    const step = Math.max(1, Math.ceil(xMax / 10));
    for (let v = 0; v <= xMax; v += step) ctx.fillText(String(v), x(v), H - B + 16);
    ctx.fillText("turn", (L + W - R) / 2, H - 2);
    ctx.save(); ctx.translate(16, (T + H - B) / 2); ctx.rotate(-Math.PI / 2);
    ctx.fillText(opts.yLabel || "", 0, 0); ctx.restore();
    ctx.textAlign = "left";
    for (const [px, colour] of opts.marks || []) {
      ctx.fillStyle = colour; ctx.fillRect(x(px) - 2, H - B - 6, 4, 6);
    }
    let i = 0;
    for (const [name, pts] of Object.entries(series)) {
      const colour = COLOURS[name] || PALETTE[i % PALETTE.length];
      ctx.strokeStyle = colour; ctx.fillStyle = colour; ctx.lineWidth = 2.5;
      ctx.beginPath();
      pts.forEach(([px, py], k) => (k ? ctx.lineTo(x(px), y(py)) : ctx.moveTo(x(px), y(py))));
      ctx.stroke();
      if (pts.length < 60) for (const [px, py] of pts) { ctx.beginPath(); ctx.arc(x(px), y(py), 3, 0, 7); ctx.fill(); }
      ctx.fillText(name, W - R + 12, T + 16 + 20 * i);
      i += 1;
    }
    if ((opts.marks || []).length) {  // what the ticks on the turn axis are
      const yl = T + 16 + 20 * i + 8;
      ctx.fillStyle = "#2a9d8f"; ctx.fillRect(W - R + 12, yl - 9, 4, 9);
      ctx.fillStyle = "#e76f51"; ctx.fillRect(W - R + 40, yl - 9, 4, 9);
      ctx.fillStyle = "#1d2b3a"; ctx.fillText("+", W - R + 20, yl); ctx.fillText("− reward", W - R + 48, yl);
    }
  }

  return {lines};
})();
