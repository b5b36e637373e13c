// The experimenter console: the turn, reward keys, correction, undo, end, abort with a
// reason, notes, and the plots after every turn. Every input goes to the server at once.
"use strict";

const $ = (id) => document.getElementById(id);
const view = {state: null, drawn: [], readonly: false};
window.dalogConsole = view;  // for the browser tests and the benchmark

const link = new Station.Link("console", {
  status: (state, pending) => {
    const el = $("link");
    el.className = `status ${state}`;
    el.textContent = state + (pending ? ` (${pending} unsent)` : "");
  },
  message: (msg) => {
    if (msg.type === "welcome") setReadonly(msg.readonly);
    if (msg.type === "error") logLine(msg.message);
    if (msg.state) show(msg.state);
  },
});

function setReadonly(readonly) {
  view.readonly = readonly;
  $("banner").classList.toggle("hidden", !readonly);
  for (const b of document.querySelectorAll(".panel button, .panel input")) b.disabled = readonly;
}

function logLine(text) {
  const div = document.createElement("div");
  div.textContent = `${new Date().toLocaleTimeString()} ${text}`;
  $("log").prepend(div);
}

function show(s) {
  view.state = s;
  $("file").textContent = s.file;
  $("who").textContent = `participant ${s.participant}`;
  $("participant").textContent = s.participant;
  $("learner").textContent = s.learner;
  $("seed").textContent = String(s.seed);
  $("answered").textContent = String(s.answered);
  $("turn").textContent = String(s.turn);
  $("phase").textContent = s.ended ? `session ended (${s.ended})` :
    {idle: "waiting for an object", perceived: "waiting for the utterance",
     decided: "waiting for the reward"}[s.phase];
  $("object").textContent = s.object || "-";
  const u = s.utterance || {};
  $("utterance").textContent = u.text !== undefined ? (u.text || "(parsed)") : "-";
  $("parse").textContent = u.word ? `${u.word} + ${u.particle} (${u.label})` : "-";
  const d = s.decision || {};
  $("response").textContent = d.motion ? `${d.motion}, ${d.speech}` +
    (d.belief ? ` (belief ${d.belief})` : "") + (d.attempt ? ` attempt ${d.attempt}` : "") : "-";
  $("undo").disabled = view.readonly || !s.can_undo;
  const m = s.media || {};
  $("media").textContent = `${m.frame || 0} frames, ${m.audio || 0} sound blocks`;
  $("pages").textContent = s.pages.map((p) =>
    `${p.role}${p.control ? "*" : ""}: ${p.connected ? "open" : "CLOSED (the session waits)"}`).join(" · ");
  const me = s.pages.find((p) => p.client === link.client);
  if (me) setReadonly(!me.control);
  $("log").innerHTML = "";
  for (const e of s.errors) logLine(e);
  $("notes").innerHTML = "";
  for (const n of s.notes || []) {
    const div = document.createElement("div");
    div.textContent = `turn ${n.turn} · ${new Date(n.time_ns / 1e6).toLocaleTimeString()} · ${n.kind === "abort" ? "ABORT: " : ""}${n.text}`;
    $("notes").prepend(div);
  }
  draw(s);
}

function draw(s) {
  const rows = s.rows || [];
  const particle = (s.utterance && s.utterance.particle) || (rows.length ? rows[rows.length - 1].particle : "");
  for (const el of document.querySelectorAll(".particle")) el.textContent = particle || "-";
  const xMax = Math.max(s.turn, 1);
  const mine = rows.filter((r) => r.particle === particle);
  for (const [canvas, names] of [["motion", ["motion", "process"]], ["speech", ["speech"]]]) {
    const series = {};
    for (const r of mine) {
      const block = names.find((n) => r.blocks[n]);
      if (!block) continue;
      for (const [a, p] of Object.entries(r.blocks[block])) (series[a] = series[a] || []).push([r.turn, p]);
    }
    Plots.lines($(canvas), series, {yMin: 0, yMax: 1, xMax, yLabel: "P(action)",
      yTicks: [0, 0.5, 1], marks: mine.map((r) => [r.turn, r.reward > 0 ? "#2a9d8f" : "#e76f51"])});
  }
  const walk = {};
  const level = {};
  for (const r of rows) {
    level[r.particle] = (level[r.particle] || 0) + (r.label === "yes" ? 1 : -1);
    (walk[r.particle] = walk[r.particle] || [[0, 0]]).push([r.turn, level[r.particle]]);
  }
  Plots.lines($("walk"), walk, {xMax, yLabel: "Yes − No",
    marks: rows.map((r) => [r.turn, r.reward > 0 ? "#2a9d8f" : "#e76f51"])});
  view.drawn.push({answered: s.answered, at: performance.now()});
}

function send(type, fields) { if (!view.readonly) link.send(type, fields); }

function say() {
  const text = $("say").value.trim();
  if (!text) return;
  const s = view.state;
  if (s && s.phase === "decided") send("correction", {target: "utterance", text, reason: "console"});
  else send("utterance", {text});
  $("say").value = "";
}

function note() {
  const text = $("note").value.trim();
  if (text) send("note", {text});
  $("note").value = "";
}

function abort() {
  const reason = prompt("Abort the session: the reason (recorded)");
  if (reason && reason.trim()) send("abort", {reason: reason.trim()});
}

async function main() {
  const info = await link.start();
  info.objects.forEach((name, i) => {
    const b = document.createElement("button");
    b.type = "button";
    b.dataset.object = name;
    b.innerHTML = `${name}<kbd>${i + 1}</kbd>`;
    b.onclick = () => objectKey(name);
    $("objects").appendChild(b);
  });
  view.objects = info.objects;
  $("say").onkeydown = (e) => { if (e.key === "Enter") say(); };
  $("note").onkeydown = (e) => { if (e.key === "Enter") note(); if (e.key === "Escape") $("note").blur(); };
  $("plus").onclick = () => send("reward", {value: 1});
  $("minus").onclick = () => send("reward", {value: -1});
  $("undo").onclick = () => send("undo", {reason: "console"});
  $("correct").onclick = () => $("say").focus();
  $("end").onclick = () => { if (confirm("End the session?")) send("end"); };
  $("abort").onclick = abort;
  $("take").onclick = () => link.control("take_control");
  document.addEventListener("keydown", (e) => {
    if (e.target.tagName === "INPUT" || view.readonly) return;
    const k = e.key;
    if (k === "+" || k === "=") send("reward", {value: 1});
    else if (k === "-") send("reward", {value: -1});
    else if (k === "u") send("undo", {reason: "console"});
    else if (k === "c") { e.preventDefault(); $("say").focus(); }
    else if (k === "n") { e.preventDefault(); $("note").focus(); }
    else if (/^[1-9]$/.test(k) && view.objects[Number(k) - 1]) objectKey(view.objects[Number(k) - 1]);
  });
  view.ready = true;
}

function objectKey(name) {
  const s = view.state;
  if (s && s.phase !== "idle" && s.object !== name)
    send("correction", {target: "perception", object: name, reason: "console"});
  else send("perception", {object: name});
}

main();
