// The participant page: the robot, the objects, what to say, + and -, camera and microphone.
"use strict";

const TEXT = {
  ja: {title: "ロボットと話そう", preflight: "はじめる前に", allow: "カメラとマイクを使う",
       preflight_help: "カメラとマイクで、このセッションを記録します。使わなくても参加できます。",
       camera: "カメラ", microphone: "マイク", level: "音量", start: "はじめる",
       show: "ロボットに見せるもの:", say: "ロボットに言うこと（ローマ字・かな・英語）:",
       send: "言う", speak: "話す", stop: "話し終わった", heard: "ロボットが聞いたこと:",
       judge: "ロボットの反応はどうでしたか？", ended: "セッションは終わりました。ありがとうございました。",
       connected: "接続中", disconnected: "再接続しています…", connecting: "接続しています…",
       ended_state: "終了", refused: "使わない", unavailable: "見つかりません", lang: "English",
       none: "（なし）"},
  en: {title: "Talk with the robot", preflight: "Before we begin", allow: "Use camera and microphone",
       preflight_help: "The camera and microphone record this session. You can take part without them.",
       camera: "Camera", microphone: "Microphone", level: "Level", start: "Start",
       show: "Show the robot:", say: "Say to the robot (romaji, kana or English):",
       send: "Say", speak: "Speak", stop: "Done speaking", heard: "The robot heard:",
       judge: "How was the robot's response?", ended: "The session is over. Thank you.",
       connected: "connected", disconnected: "reconnecting…", connecting: "connecting…",
       ended_state: "ended", refused: "not used", unavailable: "not found", lang: "日本語",
       none: "(none)"},
};

const $ = (id) => document.getElementById(id);
const page = {lang: "ja", robot: null, lastDecision: null, streams: {}, fps: 5,
              speakingSince: null, stats: {frames: 0, audio: 0}, state: null};
window.dalogPage = page;  // for the browser tests and the benchmark

function t(key) { return TEXT[page.lang][key] || key; }

function translate() {
  document.documentElement.lang = page.lang;
  for (const el of document.querySelectorAll("[data-t]")) el.textContent = t(el.dataset.t);
  $("lang").textContent = t("lang");
  $("speak").textContent = page.speakingSince === null ? t("speak") : t("stop");
  link.setState(link.state);
}

const link = window.dalogLink = new Station.Link("participant", {
  status: (state, pending) => {
    const el = $("link");
    el.className = `status ${state}`;
    el.textContent = t(state === "ended" ? "ended_state" : state) + (pending ? ` (${pending})` : "");
  },
  message: (msg) => { if (msg.state) show(msg.state); },
  clock: () => startStreaming(),
});

function show(state) {
  page.state = state;
  const shown = $("shown");
  shown.innerHTML = state.object ? Robot.objectSvg(state.object) : "";
  shown.dataset.object = state.object || "";
  for (const b of document.querySelectorAll(".object"))
    b.classList.toggle("chosen", b.dataset.object === state.object);
  const u = state.utterance || {};
  $("heard").textContent = u.text !== undefined
    ? `${u.text || t("none")} → ${u.word}, ${u.particle}` : "";
  const d = state.decision || {};
  if (d.seq !== undefined && d.seq !== page.lastDecision) {
    const first = page.lastDecision === null && !page.started;
    page.lastDecision = d.seq;
    if (!first) respond(d);
  }
  if (state.ended) {
    $("ended").classList.remove("hidden");
    for (const b of document.querySelectorAll("#controls button, #controls input")) b.disabled = true;
    stopStreaming();
  }
}

function respond(d) {
  if (page.robot) page.robot.move(d.motion);
  const speech = page.config && page.config.speeches[d.speech];
  const bubble = $("bubble");
  if (speech && speech.bubble && speech.bubble[page.lang]) {
    bubble.textContent = speech.bubble[page.lang];
    bubble.classList.remove("hidden");
    setTimeout(() => bubble.classList.add("hidden"), 1500);
  }
  if (speech && speech.clip) {
    const audio = page.clips[speech.clip];
    audio.currentTime = 0;
    audio.play().then(() => { page.robot.played.clips += 1; }).catch(() => {});
  }
}

// ---- preflight: camera preview, microphone level, devices, refusals recorded
async function ask() {
  await openMedium("camera", $("camera").value);
  await openMedium("microphone", $("microphone").value);
  await listDevices();
  page.asked = true;
}

async function openMedium(medium, deviceId) {
  const old = page.streams[medium];
  if (old) for (const tr of old.getTracks()) tr.stop();
  const constraints = medium === "camera"
    ? {video: deviceId ? {deviceId: {exact: deviceId}} : {width: 640, height: 480}}
    : {audio: deviceId ? {deviceId: {exact: deviceId}} : true};
  try {
    const stream = await navigator.mediaDevices.getUserMedia(constraints);
    page.streams[medium] = stream;
    if (medium === "camera") $("preview").srcObject = stream;
    else meter(stream);
  } catch (err) {
    delete page.streams[medium];
    const state = err && err.name === "NotAllowedError" ? "refused" : "unavailable";
    link.send("media", {medium, state, detail: `${err.name}: ${err.message}`.slice(0, 900)});
    $("media-note").textContent = `${t(medium)}: ${t(state)}`;
  }
}

async function listDevices() {
  if (!navigator.mediaDevices || !navigator.mediaDevices.enumerateDevices) return;
  const devices = await navigator.mediaDevices.enumerateDevices();
  for (const [medium, kind] of [["camera", "videoinput"], ["microphone", "audioinput"]]) {
    const select = $(medium);
    const current = page.streams[medium] && page.streams[medium].getTracks()[0].getSettings().deviceId;
    select.innerHTML = "";
    for (const d of devices.filter((x) => x.kind === kind)) {
      const o = document.createElement("option");
      o.value = d.deviceId;
      o.textContent = d.label || d.deviceId.slice(0, 8);
      o.selected = d.deviceId === current;
      select.appendChild(o);
    }
  }
}

function meter(stream) {
  const ctx = new AudioContext();
  const analyser = ctx.createAnalyser();
  ctx.createMediaStreamSource(stream).connect(analyser);
  const data = new Float32Array(analyser.fftSize);
  const tick = () => {
    analyser.getFloatTimeDomainData(data);
    let sum = 0;
    for (const x of data) sum += x * x;
    $("level").value = Math.min(1, Math.sqrt(sum / data.length) * 4);
    if (!page.started) requestAnimationFrame(tick);
    else ctx.close();
  };
  tick();
}

// ---- the session: media streamed once the page's clock offset is known
async function start() {
  page.started = true;
  for (const audio of Object.values(page.clips)) {  // the start click is the gesture that
    audio.muted = true;                            // lets the robot speak later
    try { await audio.play(); audio.pause(); audio.currentTime = 0; } catch (e) { /* next time */ }
    audio.muted = false;
  }
  $("preflight").classList.add("hidden");
  $("stage").classList.remove("hidden");
  page.lastDecision = page.state && page.state.decision ? page.state.decision.seq : null;
  for (const medium of ["camera", "microphone"]) {
    const s = page.streams[medium];
    if (!s) continue;
    const track = s.getTracks()[0];
    const encoding = medium === "camera" ? await chooseEncoding(track) : "pcm-s16";
    page.encoding = medium === "camera" ? encoding : page.encoding;
    link.send("media", {medium, state: "granted", device: (track.label || "").slice(0, 200), encoding});
  }
  const on = Object.keys(page.streams).map((m) => t(m)).join(" · ");
  $("recording").textContent = on ? `● ${on}` : "";
  startStreaming();
}

async function chooseEncoding(track) {
  // WebCodecs video where the browser can encode it (tried), else a JPEG per frame
  if (page.video === "jpeg" || !("VideoEncoder" in window)) return "jpeg";
  const s = track.getSettings();
  try {
    const r = await VideoEncoder.isConfigSupported({codec: "avc1.42E01F", width: s.width || 640,
      height: s.height || 480, avc: {format: "annexb"}});
    return r.supported ? "h264" : "jpeg";
  } catch (e) { return "jpeg"; }
}

function startStreaming() {
  if (!page.started || !link.clockReady || page.streaming) return;
  page.streaming = true;
  if (page.streams.camera) streamCamera(page.streams.camera);
  if (page.streams.microphone) streamMicrophone(page.streams.microphone);
}

function stopStreaming() {
  for (const s of Object.values(page.streams)) for (const tr of s.getTracks()) tr.stop();
  if (page.timer) clearInterval(page.timer);
  page.streaming = false;
}

function streamCamera(stream) {
  const video = $("preview");
  const canvas = document.createElement("canvas");
  const settings = stream.getTracks()[0].getSettings();
  canvas.width = settings.width || 640;
  canvas.height = settings.height || 480;
  const ctx = canvas.getContext("2d");
  let encoder = null;
  if (page.encoding === "h264") {
    encoder = new VideoEncoder({
      output: (chunk, meta) => {
        const bytes = new Uint8Array(chunk.byteLength);
        chunk.copyTo(bytes);
        if (link.media("frame", {t: page.frameTimes.shift() || Station.nowNs(), fmt: "h264"}, bytes.buffer))
          page.stats.frames += 1;
      },
      error: () => { page.encoding = "jpeg"; encoder = null; },
    });
    encoder.configure({codec: "avc1.42E01F", width: canvas.width, height: canvas.height,
                       avc: {format: "annexb"}});
    page.frameTimes = [];
  }
  let n = 0;
  page.timer = setInterval(() => {
    if (!link.clockReady || video.readyState < 2) return;
    const captured = Station.nowNs();
    ctx.drawImage(video, 0, 0, canvas.width, canvas.height);
    if (encoder) {
      page.frameTimes.push(captured);
      const frame = new VideoFrame(canvas, {timestamp: captured / 1000});
      encoder.encode(frame, {keyFrame: n++ % (page.fps * 2) === 0});
      frame.close();
      return;
    }
    canvas.toBlob(async (blob) => {
      if (blob && link.media("frame", {t: captured, fmt: "jpeg"}, await blob.arrayBuffer()))
        page.stats.frames += 1;
    }, "image/jpeg", 0.7);
  }, 1000 / page.fps);
}

async function streamMicrophone(stream) {
  const rate = 16000;
  const ctx = new AudioContext({sampleRate: rate});
  await ctx.audioWorklet.addModule("/static/pcm-worklet.js");
  const tap = new AudioWorkletNode(ctx, "pcm-tap");
  ctx.createMediaStreamSource(stream).connect(tap);
  const block = rate / 10;  // 100 ms
  let buf = new Int16Array(block);
  let used = 0;
  tap.port.onmessage = (ev) => {
    const samples = ev.data;
    for (let i = 0; i < samples.length; i++) {
      buf[used++] = Math.max(-32768, Math.min(32767, Math.round(samples[i] * 32767)));
      if (used === block) {
        const t = Station.nowNs() - Math.round(block / rate * 1e9);
        if (link.media("audio", {t, fmt: "pcm-s16", rate, channels: 1}, buf.buffer))
          page.stats.audio += block;
        buf = new Int16Array(block);
        used = 0;
      }
    }
  };
  page.audioContext = ctx;
}

// ---- inputs: each goes to the server the moment it happens
function say() {
  const text = $("sentence").value.trim();
  if (!text) return;
  link.send("utterance", {text});
  $("sentence").value = "";
}

function speak() {
  if (page.speakingSince === null) {
    page.speakingSince = Station.nowNs();
    $("speak").classList.add("speaking");
  } else {
    link.send("span", {start: page.speakingSince, end: Station.nowNs()});
    page.speakingSince = null;
    $("speak").classList.remove("speaking");
  }
  translate();
}

async function main() {
  const info = await link.start();
  page.lang = new URLSearchParams(location.search).get("lang") || info.language || "ja";
  page.fps = info.camera_fps || 5;
  page.video = info.video || "auto";
  page.config = await (await fetch("/robot.json")).json();
  page.robot = new Robot.View($("robot"), page.config);
  page.clips = {};
  for (const speech of Object.values(page.config.speeches)) {
    if (!speech.clip || page.clips[speech.clip]) continue;
    const audio = document.createElement("audio");
    audio.preload = "auto";
    audio.src = `/clips/${speech.clip}`;
    $("clips").appendChild(audio);
    page.clips[speech.clip] = audio;
  }
  const objects = $("objects");
  for (const name of info.objects) {
    const b = document.createElement("button");
    b.type = "button";
    b.className = "object";
    b.dataset.object = name;
    b.setAttribute("aria-label", name);
    b.innerHTML = Robot.objectSvg(name);
    b.onclick = () => link.send("perception", {object: name});
    objects.appendChild(b);
  }
  $("lang").onclick = () => { page.lang = page.lang === "ja" ? "en" : "ja"; translate(); };
  $("ask").onclick = ask;
  for (const medium of ["camera", "microphone"])  // another device: opened at once
    $(medium).onchange = () => { if (page.asked) openMedium(medium, $(medium).value); };
  $("start").onclick = start;
  $("send").onclick = say;
  $("sentence").onkeydown = (e) => { if (e.key === "Enter") say(); };
  $("speak").onclick = speak;
  $("plus").onclick = () => link.send("reward", {value: 1});
  $("minus").onclick = () => link.send("reward", {value: -1});
  document.addEventListener("keydown", (e) => {
    if (e.target.tagName === "INPUT") return;
    if (e.key === "+" || e.key === "=") link.send("reward", {value: 1});
    if (e.key === "-") link.send("reward", {value: -1});
  });
  translate();
  if (info.replay) {  // a recorded session played back: nothing to ask, nothing to send
    page.started = true;
    $("preflight").classList.add("hidden");
    $("stage").classList.remove("hidden");
    for (const b of document.querySelectorAll("#controls button, #controls input")) b.disabled = true;
    $("recording").textContent = `▶ ${info.file}`;
  } else {
    await listDevices();
  }
  page.ready = true;
}

main();
