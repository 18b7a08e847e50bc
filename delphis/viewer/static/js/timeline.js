// The timeline: a canvas strip with blackouts shaded, a comms-activity histogram,
// detections, how far the log has loaded, and the cursor. Click or drag to seek.

import { clockText } from "./util.js";

export class Timeline {
  constructor(canvas, { onSeek }) {
    this.canvas = canvas;
    this.onSeek = onSeek;
    this.t0 = 0; this.t1 = 1; this.t = 0;
    this.mission = null;
    this.binsKey = null;
    this.dragging = false;
    canvas.addEventListener("pointerdown", (e) => {
      this.dragging = true;
      canvas.setPointerCapture(e.pointerId);
      this._seekAt(e);
    });
    canvas.addEventListener("pointermove", (e) => { if (this.dragging) this._seekAt(e); });
    const stop = () => { this.dragging = false; };
    canvas.addEventListener("pointerup", stop);
    canvas.addEventListener("pointercancel", stop);
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  _geom() {
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    return { w, h, left: 8, right: w - 8 };
  }

  _seekAt(e) {
    const r = this.canvas.getBoundingClientRect();
    const { left, right } = this._geom();
    const f = Math.min(1, Math.max(0, (e.clientX - r.left - left) / Math.max(1, right - left)));
    this.onSeek(this.t0 + f * (this.t1 - this.t0));
  }

  set(mission, t) {
    this.mission = mission;
    this.t0 = mission.t0;
    this.t1 = Math.max(mission.tEnd, mission.t0 + 1);
    this.t = t;
    this.draw();
  }

  xOf(t) {
    const { left, right } = this._geom();
    return left + ((t - this.t0) / (this.t1 - this.t0)) * (right - left);
  }

  _bins(width) {
    const m = this.mission;
    const key = `${m.receiveIdx.length}|${width}|${this.t1}`;
    if (key === this.binsKey) return this.bins;
    const bins = new Uint32Array(Math.max(1, Math.floor(width)));
    for (const i of m.receiveIdx) {
      const b = Math.floor(((m.events[i].t - this.t0) / (this.t1 - this.t0)) * (bins.length - 1));
      if (b >= 0 && b < bins.length) bins[b]++;
    }
    this.bins = bins; this.binsKey = key;
    return bins;
  }

  draw() {
    const c = this.canvas, m = this.mission;
    const dpr = window.devicePixelRatio || 1;
    const { w, h, left, right } = this._geom();
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
    }
    const g = c.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    g.fillStyle = "#f1f4f7";
    g.fillRect(left, 0, right - left, h - 16);
    if (!m) return;
    // Played part.
    const x = this.xOf(this.t);
    g.fillStyle = "rgba(30, 90, 200, 0.10)";
    g.fillRect(left, 0, x - left, h - 16);
    // Blackouts.
    g.fillStyle = "rgba(205, 45, 45, 0.38)";
    for (const b of m.blackouts) {
      const x0 = this.xOf(b.t), x1 = this.xOf(Math.min(b.until, this.t1));
      g.fillRect(x0, 0, Math.max(2, x1 - x0), h - 16);
    }
    // Comms activity.
    const bins = this._bins(right - left);
    let max = 1;
    for (const v of bins) if (v > max) max = v;
    g.fillStyle = "rgba(0, 140, 160, 0.65)";
    const barH = (h - 16) * 0.45;
    for (let i = 0; i < bins.length; i++) {
      if (!bins[i]) continue;
      const bh = Math.max(1, (bins[i] / max) * barH);
      g.fillRect(left + i, h - 16 - bh, 1, bh);
    }
    // Detections.
    g.fillStyle = "#222";
    for (const i of m.detectIdx) {
      const x = this.xOf(m.events[i].t);
      g.beginPath(); g.moveTo(x, 2); g.lineTo(x - 4, 9); g.lineTo(x + 4, 9); g.closePath(); g.fill();
    }
    // Ticks.
    g.fillStyle = "#556"; g.font = "11px system-ui, sans-serif"; g.textBaseline = "top";
    const span = this.t1 - this.t0;
    const steps = [1, 2, 5, 10, 20, 30, 60, 120, 300, 600, 1200, 1800, 3600, 7200];
    const step = steps.find((s) => span / s <= Math.max(2, (right - left) / 90)) || 14400;
    for (let t = Math.ceil(this.t0 / step) * step; t <= this.t1; t += step) {
      const x = this.xOf(t);
      g.fillRect(x, h - 16, 1, 4);
      const label = span >= 600 ? clockText(t).slice(0, 8) : `${t.toFixed(0)} s`;
      g.fillText(label, Math.min(Math.max(x - 18, 0), w - 50), h - 12);
    }
    // Cursor.
    g.fillStyle = "#1a4fb8";
    g.fillRect(x - 1, 0, 2, h - 16);
    g.beginPath(); g.arc(x, (h - 16) / 2, 5, 0, 2 * Math.PI); g.fill();
  }
}
