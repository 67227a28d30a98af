// slung replay: a self-contained 3D view of a run on a 2D canvas (no libraries).
"use strict";
window.addEventListener("error", function () {
  document.body.dataset.errors = String(Number(document.body.dataset.errors || 0) + 1);
});
(function () {
  const D = JSON.parse(document.getElementById("data").textContent);
  // A frame: per quadrotor position and quaternion (7), the load's position (3), a rigid
  // load's quaternion (4), then the tensions (n).
  const n = D.n, body = D.body || null, tens = 7 * n + 3 + (body ? 4 : 0);
  const frames = D.frames, times = D.times, count = times.length;
  const canvas = document.getElementById("view"), ctx = canvas.getContext("2d");
  const slider = document.getElementById("slider"), label = document.getElementById("time");
  const playButton = document.getElementById("play"), speedSelect = document.getElementById("speed");
  slider.max = String(count - 1);

  // Bounds of everything drawn, for the camera and the ground grid.
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  function grow(x, y, z) {
    const p = [x, y, z];
    for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); }
  }
  for (let f = 0; f < count; f++) {
    const a = frames[f];
    for (let i = 0; i < n; i++) grow(a[7 * i], a[7 * i + 1], a[7 * i + 2]);
    grow(a[7 * n], a[7 * n + 1], a[7 * n + 2]);
  }
  if (D.reference) for (const p of D.reference) grow(p[0], p[1], p[2]);
  // The environment (obstacles, bounds) and the run's contacts, when it was checked.
  const W = D.world || null, obstacles = W ? W.obstacles : [], contacts = W ? W.contacts : [];
  function extent(o) { // half extents of an obstacle's axis-aligned bounding box
    if (o.kind === "box") {
      const c = Math.abs(Math.cos(o.yaw)), s = Math.abs(Math.sin(o.yaw)), h = o.size.map(v => v / 2);
      return [c * h[0] + s * h[1], s * h[0] + c * h[1], h[2]];
    }
    if (o.kind === "cylinder") return [o.radius, o.radius, o.height / 2];
    return [o.radius, o.radius, o.radius];
  }
  for (const o of obstacles) {
    const e = extent(o);
    grow(o.center[0] - e[0], o.center[1] - e[1], o.center[2] - e[2]);
    grow(o.center[0] + e[0], o.center[1] + e[1], o.center[2] + e[2]);
  }
  if (W && W.bounds) { grow(...W.bounds[0]); grow(...W.bounds[1]); }
  const center = [0, 1, 2].map(k => (lo[k] + hi[k]) / 2);
  const radius = Math.max(1, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2);
  const ground = lo[2] - 0.2;
  const home = { az: -0.9, el: 0.35, dist: 2.4 * radius, target: center.slice() };
  let cam = JSON.parse(JSON.stringify(home));

  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function unit(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  let eye, fwd, right, up, focal, cx, cy;
  function setCamera() {
    const ce = Math.cos(cam.el);
    eye = [cam.target[0] + cam.dist * ce * Math.cos(cam.az), cam.target[1] + cam.dist * ce * Math.sin(cam.az),
      cam.target[2] + cam.dist * Math.sin(cam.el)];
    fwd = unit(sub(cam.target, eye));
    right = unit(cross(fwd, [0, 0, 1]));
    up = cross(right, fwd);
    focal = 0.9 * Math.min(canvas.width, canvas.height);
    cx = canvas.width / 2; cy = canvas.height / 2;
  }
  function project(p) {
    const d = sub(p, eye), z = Math.max(dot(d, fwd), 1e-3);
    return [cx + focal * dot(d, right) / z, cy - focal * dot(d, up) / z, z];
  }
  function rotate(q, v) { // q = [w, x, y, z], body -> world
    const w = q[0], u = [q[1], q[2], q[3]];
    const t = cross(u, v).map(c => 2 * c);
    const c2 = cross(u, t);
    return [v[0] + w * t[0] + c2[0], v[1] + w * t[1] + c2[1], v[2] + w * t[2] + c2[2]];
  }
  function line(a, b, color, width, dash) {
    const p = project(a), q = project(b);
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.setLineDash(dash || []);
    ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke();
  }
  function polyline(points, color, width, dash) {
    if (points.length < 2) return;
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.setLineDash(dash || []);
    ctx.beginPath();
    points.forEach((pt, k) => { const p = project(pt); if (k === 0) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]); });
    ctx.stroke();
  }
  const tlo = D.tmin < D.tmax ? D.tmin : 0, thi = D.tmax || 1;
  function tensionColor(t) { // blue (lowest taut tension) .. red (highest)
    const s = Math.max(0, Math.min(1, (t - tlo) / (thi - tlo || 1)));
    return "hsl(" + Math.round(230 * (1 - s)) + ", 85%, 45%)";
  }

  function fillPolygon(points, color) {
    ctx.fillStyle = color; ctx.beginPath();
    points.forEach((pt, k) => { const p = project(pt); if (k === 0) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]); });
    ctx.closePath(); ctx.fill();
  }
  const solidFill = "rgba(90,90,90,0.10)", solidEdge = "#777";
  function drawObstacle(o) {
    const c = o.center;
    if (o.kind === "box") {
      const h = o.size.map(v => v / 2), co = Math.cos(o.yaw), si = Math.sin(o.yaw), v = [];
      for (let k = 0; k < 8; k++) {
        const u = (k & 1 ? 1 : -1) * h[0], w = (k & 2 ? 1 : -1) * h[1], z = (k & 4 ? 1 : -1) * h[2];
        v.push([c[0] + co * u - si * w, c[1] + si * u + co * w, c[2] + z]);
      }
      for (const f of [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]) fillPolygon(f.map(k => v[k]), solidFill);
      for (let k = 0; k < 8; k++) for (const bit of [1, 2, 4]) if (!(k & bit)) line(v[k], v[k | bit], solidEdge, 1.5);
    } else if (o.kind === "cylinder") {
      const rings = [-1, 1].map(side => {
        const ring = [];
        for (let s = 0; s <= 32; s++) {
          const a = s * Math.PI / 16;
          ring.push([c[0] + o.radius * Math.cos(a), c[1] + o.radius * Math.sin(a), c[2] + side * o.height / 2]);
        }
        return ring;
      });
      // The outline seen from the camera: two vertical lines across the view direction.
      const s = unit([right[0], right[1], 0]), r = o.radius;
      const edge = sign => [c[0] + sign * r * s[0], c[1] + sign * r * s[1]];
      const a = edge(-1), b = edge(1), z0 = c[2] - o.height / 2, z1 = c[2] + o.height / 2;
      fillPolygon([[a[0], a[1], z0], [b[0], b[1], z0], [b[0], b[1], z1], [a[0], a[1], z1]], solidFill);
      for (const ring of rings) { fillPolygon(ring, solidFill); polyline(ring, solidEdge, 1.5); }
      line([a[0], a[1], z0], [a[0], a[1], z1], solidEdge, 1.5);
      line([b[0], b[1], z0], [b[0], b[1], z1], solidEdge, 1.5);
    } else {
      const p = project(c), r = focal * o.radius / p[2];
      ctx.fillStyle = solidFill; ctx.strokeStyle = solidEdge; ctx.lineWidth = 1.5; ctx.setLineDash([]);
      ctx.beginPath(); ctx.arc(p[0], p[1], r, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    }
  }
  function drawBounds(b) {
    const v = [];
    for (let k = 0; k < 8; k++) v.push([b[k & 1 ? 1 : 0][0], b[k & 2 ? 1 : 0][1], b[k & 4 ? 1 : 0][2]]);
    for (let k = 0; k < 8; k++) for (const bit of [1, 2, 4]) if (!(k & bit)) line(v[k], v[k | bit], "#9a9a9a", 1, [4, 4]);
  }
  // A strip along the bottom: the run's time, each contact a red tick, the frame a marker.
  function drawTimeline() {
    const x0 = 12, x1 = canvas.width - 12, y = canvas.height - 14, t0 = times[0], span = (times[count - 1] - t0) || 1;
    const at = t => x0 + (x1 - x0) * (t - t0) / span;
    ctx.setLineDash([]); ctx.strokeStyle = "#bbb"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x0, y); ctx.lineTo(x1, y); ctx.stroke();
    ctx.strokeStyle = "#dc0000";
    for (const c of contacts) { ctx.beginPath(); ctx.moveTo(at(c.t), y - 7); ctx.lineTo(at(c.t), y + 7); ctx.stroke(); }
    ctx.fillStyle = "#222"; ctx.beginPath(); ctx.arc(at(times[frame]), y, 4, 0, 2 * Math.PI); ctx.fill();
  }

  let frame = 0;
  function draw() {
    setCamera();
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#fafafa"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    // Ground grid, 0.5 m.
    const g = 0.5, gx0 = Math.floor((center[0] - 1.5 * radius) / g) * g, gy0 = Math.floor((center[1] - 1.5 * radius) / g) * g;
    const cells = Math.ceil(3 * radius / g);
    for (let k = 0; k <= cells; k++) {
      line([gx0 + k * g, gy0, ground], [gx0 + k * g, gy0 + cells * g, ground], "#e2e2e2", 1);
      line([gx0, gy0 + k * g, ground], [gx0 + cells * g, gy0 + k * g, ground], "#e2e2e2", 1);
    }
    if (W && W.bounds) drawBounds(W.bounds);
    for (const o of obstacles) drawObstacle(o);
    if (D.reference) polyline(D.reference, "#888", 1.5, [6, 4]);
    const a = frames[frame];
    const load = [a[7 * n], a[7 * n + 1], a[7 * n + 2]];
    const lq = body ? [a[7 * n + 3], a[7 * n + 4], a[7 * n + 5], a[7 * n + 6]] : null;
    // Where cable i is tied: the load itself, or its attachment point on a rigid load.
    const anchor = i => {
      if (!body) return load;
      const r = rotate(lq, body.attachments[i]);
      return [load[0] + r[0], load[1] + r[1], load[2] + r[2]];
    };
    const trail = [];
    for (let f = Math.max(0, frame - 300); f <= frame; f++) trail.push([frames[f][7 * n], frames[f][7 * n + 1], frames[f][7 * n + 2]]);
    polyline(trail, "rgba(0,0,0,0.35)", 1.5);
    // Shadow of the load on the ground.
    const sh = project([load[0], load[1], ground]);
    ctx.fillStyle = "rgba(0,0,0,0.12)"; ctx.beginPath(); ctx.arc(sh[0], sh[1], 6, 0, 2 * Math.PI); ctx.fill();
    for (let i = 0; i < n; i++) {
      const p = [a[7 * i], a[7 * i + 1], a[7 * i + 2]], q = [a[7 * i + 3], a[7 * i + 4], a[7 * i + 5], a[7 * i + 6]];
      const tension = a[tens + i];
      if (tension > 0) line(p, anchor(i), tensionColor(tension), 3);
      else line(p, anchor(i), "#d020d0", 2, [5, 5]);
      const l = D.arm[i], color = D.colors[i % D.colors.length];
      const arms = [[l, 0, 0], [0, l, 0], [-l, 0, 0], [0, -l, 0]].map(v => rotate(q, v));
      const at = v => [p[0] + v[0], p[1] + v[1], p[2] + v[2]];
      line(at(arms[0]), at(arms[2]), color, 3);
      line(at(arms[1]), at(arms[3]), color, 3);
      for (const arm of arms) {
        const ring = [];
        for (let s = 0; s <= 12; s++) {
          const th = s * Math.PI / 6, r = 0.45 * l;
          const v = rotate(q, [r * Math.cos(th), r * Math.sin(th), 0]);
          ring.push([p[0] + arm[0] + v[0], p[1] + arm[1] + v[1], p[2] + arm[2] + v[2]]);
        }
        polyline(ring, color, 1.5);
      }
      line(p, at(rotate(q, [0, 0, 0.25 * l])), "#333", 1.5);
    }
    if (body) {
      // The box: its 8 corners rotated by the load's attitude, 12 edges.
      const h = body.size.map(s => s / 2), c = [];
      for (let k = 0; k < 8; k++) {
        const v = rotate(lq, [(k & 1 ? 1 : -1) * h[0], (k & 2 ? 1 : -1) * h[1], (k & 4 ? 1 : -1) * h[2]]);
        c.push([load[0] + v[0], load[1] + v[1], load[2] + v[2]]);
      }
      for (let k = 0; k < 8; k++) for (const bit of [1, 2, 4]) if (!(k & bit)) line(c[k], c[k | bit], "#222", 2);
      for (let i = 0; i < n; i++) {
        const ap = project(anchor(i));
        ctx.fillStyle = "#222"; ctx.beginPath(); ctx.arc(ap[0], ap[1], 3, 0, 2 * Math.PI); ctx.fill();
      }
    } else {
      const lp = project(load), r = Math.max(4, 0.06 * focal / lp[2]);
      ctx.setLineDash([]);
      ctx.fillStyle = "#222"; ctx.beginPath(); ctx.arc(lp[0], lp[1], r, 0, 2 * Math.PI); ctx.fill();
    }
    // Legend.
    ctx.font = "13px sans-serif"; ctx.fillStyle = "#222";
    ctx.fillText(D.title, 12, 20);
    for (let s = 0; s <= 100; s++) { ctx.fillStyle = tensionColor(tlo + s / 100 * (thi - tlo)); ctx.fillRect(12 + s * 1.5, 30, 2, 10); }
    ctx.fillStyle = "#222";
    ctx.fillText("taut: " + tlo.toFixed(2) + " .. " + thi.toFixed(2) + " N", 170, 40);
    ctx.strokeStyle = "#d020d0"; ctx.setLineDash([5, 5]); ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(12, 56); ctx.lineTo(162, 56); ctx.stroke(); ctx.setLineDash([]);
    ctx.fillText("slack", 170, 60);
    if (D.reference) { ctx.strokeStyle = "#888"; ctx.setLineDash([6, 4]); ctx.beginPath(); ctx.moveTo(12, 74); ctx.lineTo(162, 74); ctx.stroke(); ctx.setLineDash([]); ctx.fillText("reference", 170, 78); }
    // Contacts so far: a red ring where each happened, listed under the legend.
    const now = times[frame], seen = contacts.filter(c => c.t <= now + 1e-9);
    ctx.font = "13px sans-serif";
    seen.forEach((c, k) => {
      const p = project(c.at);
      ctx.strokeStyle = "#dc0000"; ctx.lineWidth = 2.5; ctx.setLineDash([]);
      ctx.beginPath(); ctx.arc(p[0], p[1], 9, 0, 2 * Math.PI); ctx.stroke();
      if (k < 8) { ctx.fillStyle = "#dc0000"; ctx.fillText("contact: " + c.what, 12, 100 + 18 * k); }
    });
    if (seen.length > 8) ctx.fillText("... " + (seen.length - 8) + " more", 12, 100 + 18 * 8);
    if (W) drawTimeline();
    document.body.dataset.obstacles = String(obstacles.length);
    document.body.dataset.contacts = String(seen.length);
    label.textContent = "t = " + times[frame].toFixed(3) + " s";
    slider.value = String(frame);
    document.body.dataset.frame = String(frame);
    document.body.dataset.status = "drawn";
  }

  function resize() {
    const dpr = window.devicePixelRatio || 1;
    canvas.width = Math.max(200, Math.round(canvas.clientWidth * dpr));
    canvas.height = Math.max(200, Math.round(canvas.clientHeight * dpr));
    draw();
  }
  function frameAt(t) {
    let a = 0, b = count - 1;
    while (a < b) { const m = (a + b + 1) >> 1; if (times[m] <= t) a = m; else b = m - 1; }
    return a;
  }

  let playing = false, clock = 0, simTime = times[0];
  function tick(now) {
    if (!playing) return;
    const dt = clock ? (now - clock) / 1000 : 0;
    clock = now;
    simTime += dt * Number(speedSelect.value);
    if (simTime >= times[count - 1]) { simTime = times[count - 1]; playing = false; playButton.innerHTML = "&#9654; play"; }
    frame = frameAt(simTime);
    draw();
    if (playing) requestAnimationFrame(tick);
  }
  function setPlaying(on) {
    if (on && frame >= count - 1) { frame = 0; }
    playing = on; clock = 0; simTime = times[frame];
    playButton.innerHTML = on ? "&#10074;&#10074; pause" : "&#9654; play";
    if (on) requestAnimationFrame(tick);
  }
  playButton.addEventListener("click", () => setPlaying(!playing));
  window.addEventListener("keydown", e => { if (e.code === "Space") { e.preventDefault(); setPlaying(!playing); } });
  slider.addEventListener("input", () => { frame = Number(slider.value); simTime = times[frame]; draw(); });

  let drag = null;
  canvas.addEventListener("mousedown", e => { drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 }; canvas.style.cursor = "grabbing"; });
  window.addEventListener("mouseup", () => { drag = null; canvas.style.cursor = "grab"; });
  window.addEventListener("mousemove", e => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      const s = cam.dist / focal;
      for (let k = 0; k < 3; k++) cam.target[k] -= s * (dx * right[k] - dy * up[k]);
    } else {
      cam.az -= dx * 0.01;
      cam.el = Math.max(-1.45, Math.min(1.45, cam.el + dy * 0.01));
    }
    draw();
  });
  canvas.addEventListener("contextmenu", e => e.preventDefault());
  canvas.addEventListener("wheel", e => { e.preventDefault(); cam.dist *= Math.exp(0.001 * e.deltaY); draw(); }, { passive: false });
  canvas.addEventListener("dblclick", () => { cam = JSON.parse(JSON.stringify(home)); draw(); });
  window.addEventListener("resize", resize);

  // `#t=1.5` (and `&az=..&el=..`) in the address picks the time and view, as the slider would.
  const params = new URLSearchParams(location.hash.slice(1));
  if (params.has("az")) cam.az = Number(params.get("az"));
  if (params.has("el")) cam.el = Number(params.get("el"));
  resize();
  if (params.has("t")) {
    slider.value = String(frameAt(Number(params.get("t"))));
    slider.dispatchEvent(new Event("input"));
  }
  if (params.has("play")) setPlaying(true);
  if (params.has("bench")) { // draw every frame once; report the mean drawing time
    const start = performance.now(), keep = frame;
    for (frame = 0; frame < count; frame++) draw();
    document.body.dataset.msPerFrame = ((performance.now() - start) / count).toFixed(3);
    frame = keep; draw();
  }
})();
