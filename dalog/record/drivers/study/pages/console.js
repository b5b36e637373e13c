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
  media: (header, bytes) => replayMedia(header, bytes),
  message: (msg) => {
    if (msg.type === "welcome") setReadonly(msg.readonly);
    if (msg.type === "error") logLine(msg.message);
    if (msg.state) show(msg.state);
  },
});

function setReadonly(readonly) {
  view.readonly = readonly;
  $("banner").classList.toggle("hidden", !readonly);
  for (const b of document.querySelectorAll(".panel button, .panel input"))
    if (!b.dataset.always) b.disabled = readonly;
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
  view.drawn.push({answered: s.answered, t: Station.nowNs()});  // (the benchmark's)
  if (view.drawn.length > 2000) view.drawn.shift();
}

function send(type, fields) { if (!view.readonly) link.send(type, fields); }

// ---- a replay: the recording's camera and sound as they come
const player = {audio: null, at: 0, decoder: null, frames: 0};
function replayMedia(header, bytes) {
  if (header.kind === "frame") {
    player.frames += 1;
    if (header.fmt === "jpeg") {
      const img = $("frame");
      const old = img.src;
      img.src = URL.createObjectURL(new Blob([bytes], {type: "image/jpeg"}));
      if (old) URL.revokeObjectURL(old);
    } else if (header.fmt === "h264" && "VideoDecoder" in window) {
      const canvas = $("video");
      canvas.classList.remove("hidden");
      $("frame").classList.add("hidden");
      const data = new Uint8Array(bytes);
      const key = data.length > 4 && (data[4] & 0x1f) === 7;  // starts with an SPS
      if (!player.decoder) {
        if (!key) return;
        player.decoder = new VideoDecoder({
          output: (frame) => { canvas.getContext("2d").drawImage(frame, 0, 0, canvas.width, canvas.height); frame.close(); },
          error: () => { player.decoder = null; },
        });
        player.decoder.configure({codec: "avc1.42E01F"});
      }
      player.decoder.decode(new EncodedVideoChunk({type: key ? "key" : "delta", timestamp: header.t / 1000, data}));
    }
  } else if (header.kind === "audio" && player.audio) {
    const pcm = new Int16Array(bytes);
    const ctx = player.audio;
    const buffer = ctx.createBuffer(header.channels, pcm.length / header.channels, header.rate);
    for (let c = 0; c < header.channels; c++) {
      const out = buffer.getChannelData(c);
      for (let i = 0; i < out.length; i++) out[i] = pcm[i * header.channels + c] / 32768;
    }
    const src = ctx.createBufferSource();
    src.buffer = buffer;
    src.connect(ctx.destination);
    player.at = Math.max(player.at, ctx.currentTime + 0.05);
    src.start(player.at);
    player.at += buffer.duration;
  }
}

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
  if (info.replay) {
    $("replay-media").classList.remove("hidden");
    $("banner").firstChild.textContent = `A replay of ${info.file}: read-only. `;
    $("take").classList.add("hidden");
    $("sound").onclick = () => { player.audio = player.audio || new AudioContext(); };
  }
  view.player = player;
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
