// Canvas drawings of the panel: the arm's side view from the scene, and the error plot.

const rgba = (c) => `rgba(${Math.round(c[0] * 255)},${Math.round(c[1] * 255)},${Math.round(c[2] * 255)},${c[3]})`;

// The side view shows the base frame's x-z plane (the arm's plane), z up. The view's
// bounds grow to hold every point seen (they never shrink, so the picture does not jump).
export class ArmView {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.bounds = { xmin: -0.5, xmax: 0.5, zmin: -1.0, zmax: 0.1 };
  }

  grow(scene) {
    const b = this.bounds;
    for (const entity of scene.entities) {
      for (const line of entity.lines) {
        for (const [x, , z] of line.points) {
          b.xmin = Math.min(b.xmin, x - 0.05); b.xmax = Math.max(b.xmax, x + 0.05);
          b.zmin = Math.min(b.zmin, z - 0.05); b.zmax = Math.max(b.zmax, z + 0.05);
        }
      }
    }
  }

  draw(scene, label) {
    const { canvas, ctx } = this;
    ctx.fillStyle = "#fbfbf8";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    if (!scene) return;
    this.grow(scene);
    const b = this.bounds;
    const scale = Math.min(canvas.width / (b.xmax - b.xmin), canvas.height / (b.zmax - b.zmin));
    const ox = (canvas.width - scale * (b.xmax - b.xmin)) / 2 - scale * b.xmin;
    const oz = (canvas.height - scale * (b.zmax - b.zmin)) / 2 + scale * b.zmax;
    const px = (p) => [ox + scale * p[0], oz - scale * p[2]];
    // the mounting plate at the base
    ctx.fillStyle = "#888";
    ctx.fillRect(ox - 0.12 * scale, oz - 0.02 * scale, 0.24 * scale, 0.02 * scale);
    // the ghost first, so that the arm is drawn over it
    const order = [...scene.entities].sort((a, e) => (a.id === "reference" ? -1 : e.id === "reference" ? 1 : 0));
    for (const entity of order) {
      for (const line of entity.lines) {
        ctx.strokeStyle = rgba(line.color);
        ctx.lineWidth = Math.max(1, line.thickness * scale);
        ctx.lineCap = "round";
        ctx.beginPath();
        line.points.forEach((p, i) => {
          const [x, y] = px(p);
          if (i === 0 || (line.segments && i % 2 === 0)) ctx.moveTo(x, y);
          else ctx.lineTo(x, y);
        });
        ctx.stroke();
      }
      for (const sphere of entity.spheres) {
        const [x, y] = px(sphere.position);
        ctx.fillStyle = rgba(sphere.color);
        ctx.beginPath();
        ctx.arc(x, y, Math.max(2, 0.5 * sphere.diameter * scale), 0, 2 * Math.PI);
        ctx.fill();
      }
    }
    ctx.fillStyle = "#222";
    ctx.font = "14px sans-serif";
    ctx.fillText(label, 10, 20);
  }
}

const NAMES = ["s1", "s2", "s3", "θ1", "θ2", "θ3"];
const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#1f77b4", "#ff7f0e", "#2ca02c"];
// e_s in mm, e_theta in degrees
const UNITS = [{ label: "e_s [mm]", k: 1000 }, { label: "e_θ [deg]", k: 180 / Math.PI }];

// history: [{t, e: [6]}], oldest first; window [s] of sim time shown.
export function drawErrors(canvas, history, window) {
  const ctx = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height;
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, w, h);
  if (history.length < 2) return;
  const tEnd = history[history.length - 1].t;
  const left = 58, right = 70, pad = 18;
  const plotH = (h - 3 * pad) / 2;
  UNITS.forEach((unit, half) => {
    const top = pad + half * (plotH + pad);
    let limit = 1e-9;
    for (const s of history) for (let j = 0; j < 3; j++) limit = Math.max(limit, Math.abs(s.e[3 * half + j] * unit.k));
    limit *= 1.1;
    const y = (v) => top + plotH / 2 - (v * unit.k / limit) * (plotH / 2);
    const x = (t) => left + (w - left - right) * (1 - (tEnd - t) / window);
    ctx.strokeStyle = "#ccc";
    ctx.lineWidth = 1;
    ctx.strokeRect(left, top, w - left - right, plotH);
    ctx.beginPath();
    ctx.moveTo(left, top + plotH / 2);
    ctx.lineTo(w - right, top + plotH / 2);
    ctx.stroke();
    ctx.fillStyle = "#333";
    ctx.font = "12px sans-serif";
    ctx.fillText(unit.label, 4, top + 12);
    ctx.fillText(`±${limit.toPrecision(2)}`, 4, top + plotH - 2);
    for (let j = 0; j < 3; j++) {
      const k = 3 * half + j;
      ctx.strokeStyle = COLORS[k];
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      history.forEach((s, i) => (i === 0 ? ctx.moveTo(x(s.t), y(s.e[k])) : ctx.lineTo(x(s.t), y(s.e[k]))));
      ctx.stroke();
      ctx.fillStyle = COLORS[k];
      ctx.fillText(NAMES[k], w - right + 8, top + 14 + 16 * j);
    }
  });
  ctx.fillStyle = "#333";
  ctx.fillText(`last ${window} s of sim time (t = ${tEnd.toFixed(2)} s)`, left, h - 4);
}
