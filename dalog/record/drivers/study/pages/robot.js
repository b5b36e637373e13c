// The on-screen robot and the objects, drawn here (no external assets), and the robot's
// behaviours played from the config the server serves (/robot.json).
"use strict";

const Robot = (() => {
  const NS = "http://www.w3.org/2000/svg";

  const ROBOT_SVG = `
<svg viewBox="0 0 300 320" xmlns="${NS}" role="img" aria-label="robot">
  <rect x="95" y="215" width="110" height="90" rx="18" fill="#8fa3b8"/>
  <rect x="135" y="195" width="30" height="25" fill="#6d8196"/>
  <g id="head">
    <rect x="60" y="40" width="180" height="160" rx="40" fill="#c9d6e3" stroke="#4b5d70" stroke-width="4"/>
    <line x1="150" y1="40" x2="150" y2="15" stroke="#4b5d70" stroke-width="4"/>
    <circle cx="150" cy="12" r="8" fill="#e07a5f"/>
    <g id="face">
      <circle cx="115" cy="110" r="16" fill="#1d2b3a"/>
      <circle cx="185" cy="110" r="16" fill="#1d2b3a"/>
      <circle cx="120" cy="104" r="5" fill="#fff"/>
      <circle cx="190" cy="104" r="5" fill="#fff"/>
      <rect id="mouth" x="125" y="150" width="50" height="8" rx="4" fill="#1d2b3a"/>
    </g>
  </g>
</svg>`;

  const APPLE_SVG = `
<svg viewBox="0 0 100 100" xmlns="${NS}" role="img" aria-label="apple">
  <path d="M50 30 C30 15 8 30 12 55 C15 80 35 95 50 88 C65 95 85 80 88 55 C92 30 70 15 50 30 Z" fill="#d62828"/>
  <path d="M50 30 C52 20 55 12 60 6" stroke="#5b3a1a" stroke-width="5" fill="none"/>
  <path d="M55 20 C65 8 80 10 82 14 C75 22 64 24 55 20 Z" fill="#3a8d3a"/>
</svg>`;

  const BANANA_SVG = `
<svg viewBox="0 0 100 100" xmlns="${NS}" role="img" aria-label="banana">
  <path d="M15 30 C20 75 60 92 90 70 C88 66 86 64 82 64 C60 78 35 68 28 30 Z" fill="#f4c430" stroke="#b8860b" stroke-width="3"/>
  <path d="M12 26 L22 24 L28 30 L16 33 Z" fill="#6b4f1d"/>
</svg>`;

  const OBJECTS = {apple: APPLE_SVG, banana: BANANA_SVG};

  function objectSvg(name) {
    return OBJECTS[name] || `<svg viewBox="0 0 100 100" xmlns="${NS}"><text x="50" y="55" text-anchor="middle" font-size="18">${name}</text></svg>`;
  }

  // The angle of a motion at t ms: keyframes [[ms, degrees], ...], linear between them.
  function angleAt(keyframes, t) {
    if (!keyframes.length) return 0;
    if (t <= keyframes[0][0]) return keyframes[0][1];
    for (let i = 1; i < keyframes.length; i++) {
      const [t1, a1] = keyframes[i];
      const [t0, a0] = keyframes[i - 1];
      if (t <= t1) return a0 + (a1 - a0) * (t - t0) / Math.max(t1 - t0, 1);
    }
    return keyframes[keyframes.length - 1][1];
  }

  class View {
    constructor(root, config) {
      this.root = root;
      this.config = config;
      root.innerHTML = ROBOT_SVG;
      this.head = root.querySelector("#head");
      this.face = root.querySelector("#face");
      this.played = {motions: 0, clips: 0};
    }

    pose(axis, degrees) {
      if (axis === "pitch") {  // a nod: the head dips and the face looks down
        this.head.setAttribute("transform", `translate(0 ${degrees * 0.8})`);
        this.face.setAttribute("transform", `translate(0 ${degrees * 0.6})`);
      } else {  // a shake: the face turns left and right
        this.head.setAttribute("transform", `rotate(${degrees * 0.25} 150 200)`);
        this.face.setAttribute("transform", `translate(${degrees * 1.2} 0)`);
      }
    }

    move(motion) {
      const m = this.config.motions[motion];
      if (!m) return Promise.resolve();
      const kf = m.keyframes;
      const end = kf.length ? kf[kf.length - 1][0] : 0;
      this.played.motions += 1;
      this.root.dataset.motion = motion;
      return new Promise((resolve) => {
        const t0 = performance.now();
        const step = () => {
          const t = performance.now() - t0;
          this.pose(m.axis, angleAt(kf, t));
          if (t < end) requestAnimationFrame(step);
          else { this.pose(m.axis, 0); resolve(); }
        };
        requestAnimationFrame(step);
      });
    }
  }

  return {View, objectSvg, angleAt};
})();
