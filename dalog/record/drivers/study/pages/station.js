// The pages' link to the study server: every input sent the moment it happens, each with
// the session id, this page's client id and a sequence number; kept (in sessionStorage,
// so a reload keeps it too) until the server acknowledges it, and sent again after every
// reconnect from where the server says it stands. Media go as binary messages, never kept.
"use strict";

const Station = (() => {
  const nowNs = () => Math.round((performance.timeOrigin + performance.now()) * 1e6);

  class Link {
    constructor(role, handlers) {
      this.role = role;
      this.handlers = handlers;
      this.state = "connecting";
      this.ws = null;
      this.mediaSeq = 0;
      this.pings = [];
      this.clockReady = false;
      this.sent = [];  // {seq, type, t}: when each input left the page (the benchmark's)
    }

    key(name) { return `dalog.${this.role}.${name}`; }

    async start() {
      const info = await (await fetch("/session.json", {cache: "no-store"})).json();
      this.info = info;
      this.sid = info.sid;
      const store = sessionStorage;
      if (store.getItem(this.key("sid")) !== this.sid) {  // a new session: start afresh
        store.setItem(this.key("sid"), this.sid);
        store.setItem(this.key("client"), `${this.role}-${Math.random().toString(36).slice(2, 10)}`);
        store.setItem(this.key("seq"), "0");
        store.setItem(this.key("outbox"), "[]");
      }
      this.client = store.getItem(this.key("client"));
      this.seq = Number(store.getItem(this.key("seq")));
      this.outbox = JSON.parse(store.getItem(this.key("outbox")));
      this.connect();
      return info;
    }

    save() {
      sessionStorage.setItem(this.key("seq"), String(this.seq));
      sessionStorage.setItem(this.key("outbox"), JSON.stringify(this.outbox));
    }

    setState(state) {
      this.state = state;
      if (this.handlers.status) this.handlers.status(state, this.outbox.length);
    }

    connect() {
      const ws = new WebSocket(`ws://${location.host}/ws`);
      ws.binaryType = "arraybuffer";
      this.ws = ws;
      this.clockReady = false;
      ws.onopen = () => {
        ws.send(JSON.stringify({type: "hello", sid: this.sid, client: this.client, role: this.role}));
      };
      ws.onmessage = (ev) => {
        if (typeof ev.data === "string") { this.receive(JSON.parse(ev.data)); return; }
        // media from the server (a replay): header length, JSON header, the bytes
        const view = new DataView(ev.data);
        const n = view.getUint32(0);
        const header = JSON.parse(new TextDecoder().decode(new Uint8Array(ev.data, 4, n)));
        if (this.handlers.media) this.handlers.media(header, ev.data.slice(4 + n));
      };
      ws.onclose = () => {
        if (this.ws !== ws) return;
        this.setState(this.ended ? "ended" : "disconnected");
        if (!this.ended) setTimeout(() => this.connect(), 500);
      };
    }

    receive(msg) {
      if (msg.type === "welcome") {
        this.readonly = msg.readonly;
        this.mediaSeq = Math.max(this.mediaSeq, msg.media_ack || 0);
        this.drop(msg.ack);
        for (const m of this.outbox) this.ws.send(JSON.stringify(m));
        this.setState("connected");
        if (this.role === "participant" && !this.info.replay) this.ping();
      } else if (msg.type === "ack") {
        this.drop(msg.seq);
        this.setState(this.state);
      } else if (msg.type === "resend") {
        for (const m of this.outbox) if (m.seq >= msg.from) this.ws.send(JSON.stringify(m));
      } else if (msg.type === "pong") {
        this.pings.push([msg.t0, msg.t1, msg.t2, nowNs()]);
        if (this.pings.length < 8) this.ping();
        else {
          this.send("clock", {pings: this.pings});
          this.pings = [];
          this.clockReady = true;
          if (this.handlers.clock) this.handlers.clock();
        }
        return;
      }
      if (msg.state && msg.state.ended) this.ended = true;
      if (this.handlers.message) this.handlers.message(msg);
    }

    drop(ack) {
      this.outbox = this.outbox.filter((m) => m.seq > ack);
      this.save();
    }

    ping() { this.ws.send(JSON.stringify({type: "ping", t0: nowNs()})); }

    // One input: recorded by the server the moment it arrives; kept here until acknowledged.
    send(type, fields = {}) {
      this.seq += 1;
      const msg = {sid: this.sid, client: this.client, seq: this.seq, type, ...fields};
      this.outbox.push(msg);
      this.sent.push({seq: msg.seq, type, t: nowNs()});
      if (this.sent.length > 2000) this.sent.shift();
      this.save();
      if (this.ws && this.ws.readyState === WebSocket.OPEN && this.state === "connected")
        this.ws.send(JSON.stringify(msg));
      this.setState(this.state);
      return msg.seq;
    }

    control(type, fields = {}) {
      if (this.ws && this.ws.readyState === WebSocket.OPEN)
        this.ws.send(JSON.stringify({type, ...fields}));
    }

    // A camera frame or a block of sound: a 4-byte header length, a JSON header, the bytes.
    media(kind, fields, bytes) {
      if (!this.clockReady || !this.ws || this.ws.readyState !== WebSocket.OPEN) return false;
      this.mediaSeq += 1;
      const header = new TextEncoder().encode(JSON.stringify(
        {sid: this.sid, client: this.client, seq: this.mediaSeq, kind, ...fields}));
      const out = new Uint8Array(4 + header.length + bytes.byteLength);
      new DataView(out.buffer).setUint32(0, header.length);
      out.set(header, 4);
      out.set(new Uint8Array(bytes), 4 + header.length);
      this.ws.send(out);
      return true;
    }
  }

  return {Link, nowNs};
})();
