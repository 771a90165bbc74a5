// anticipate view: draws one run's timeline (app/viewer/data.py) at the slider's time.
// The scene on a 2-D canvas, the tree with every node's status and feedback, the blackboard and
// the event log. No network: everything is in the page. window.viewer is for tests and users.
(function () {
  "use strict";
  const T = JSON.parse(document.getElementById("timeline").textContent);
  const EPS = 1e-6;
  const ROBOT = "#ff00aa";  // the robot's footprint: no other drawing uses this colour
  const PERSONS = ["#1f4fbf", "#2f9944", "#997326", "#7f3f99", "#b33030"];
  const LAYERS = ["walls", "slots", "furniture_truth", "furniture", "cameras", "predicted_persons"];
  const $ = (id) => document.getElementById(id);
  const grid = T.grid;
  const scene = T.scene || { streams: {}, markers: {} };
  const streams = scene.streams || {};
  const markers = scene.markers || {};
  const canvas = $("scene");
  const ctx = canvas.getContext("2d");
  const slider = $("slider");
  let index = 0;

  // ---- lookups ---------------------------------------------------------------------------
  function gridTime(k) { return Math.round((grid.t0 + k * grid.step) * 1e6) / 1e6; }
  function gridIndex(t) {
    return Math.min(grid.tick.length - 1, Math.max(0, Math.ceil((t - grid.t0) / grid.step - EPS)));
  }
  // the last i with times[i] <= t (-1 when none): the latest sample of a stream at t
  function lastAtOrBefore(times, t) {
    let lo = 0, hi = times.length - 1, found = -1;
    while (lo <= hi) {
      const mid = (lo + hi) >> 1;
      if (times[mid] <= t + EPS) { found = mid; lo = mid + 1; } else { hi = mid - 1; }
    }
    return found;
  }
  function sample(stream, t) {
    if (!stream || !stream.t.length) return { i: -1, v: null };
    const i = lastAtOrBefore(stream.t, t);
    return { i: i, v: i < 0 ? null : stream.v[i] };
  }
  function treeAt(i) {
    let s = 0;
    for (let k = 0; k < T.trees.length; k++) if (T.trees[k].start <= i) s = k;
    return s;
  }
  // [status, feedback] of node j of tree s after tick i (changes: flat [tick, status, string] triples)
  function nodeAt(s, j, i) {
    const ch = T.trees[s].changes[j];
    let lo = 0, hi = ch.length / 3 - 1, found = -1;
    while (lo <= hi) {
      const mid = (lo + hi) >> 1;
      if (ch[3 * mid] <= i) { found = mid; lo = mid + 1; } else { hi = mid - 1; }
    }
    if (found < 0) return [T.statuses[0], ""];
    return [T.statuses[ch[3 * found + 1]], T.strings[ch[3 * found + 2]]];
  }
  function decodeCm(b64) {
    const bin = atob(b64), bytes = new Uint8Array(bin.length);
    for (let k = 0; k < bin.length; k++) bytes[k] = bin.charCodeAt(k);
    return new Int16Array(bytes.buffer);
  }

  // ---- the view: the whole scene fitted once, the same scale at every time -----------------
  const bounds = { x0: Infinity, y0: Infinity, x1: -Infinity, y1: -Infinity };
  function extend(x, y) {
    if (!isFinite(x) || !isFinite(y)) return;
    bounds.x0 = Math.min(bounds.x0, x); bounds.x1 = Math.max(bounds.x1, x);
    bounds.y0 = Math.min(bounds.y0, y); bounds.y1 = Math.max(bounds.y1, y);
  }
  function gridCorners(g) {
    const c = Math.cos(g.pose[2]), s = Math.sin(g.pose[2]), w = g.w * g.res, h = g.h * g.res;
    return [[0, 0], [w, 0], [w, h], [0, h]].map(([u, v]) => [g.pose[0] + c * u - s * v, g.pose[1] + s * u + c * v]);
  }
  (streams.map ? streams.map.v : []).forEach((g) => gridCorners(g).forEach(([x, y]) => extend(x, y)));
  ["walls", "slots", "furniture", "cameras"].forEach((ns) => {
    (markers[ns] ? markers[ns].v : []).forEach((shapes) => shapes.forEach((sh) => {
      for (let k = 0; sh.p && k + 1 < sh.p.length; k += 2) extend(sh.p[k], sh.p[k + 1]);
    }));
  });
  (streams.robot ? streams.robot.v : []).forEach((p) => extend(p[0], p[1]));
  if (!isFinite(bounds.x0)) { bounds.x0 = -5; bounds.x1 = 5; bounds.y0 = -5; bounds.y1 = 5; }
  const margin = 0.5 + T.robot_radius;
  bounds.x0 -= margin; bounds.x1 += margin; bounds.y0 -= margin; bounds.y1 += margin;
  const scale = Math.min(canvas.width / (bounds.x1 - bounds.x0), canvas.height / (bounds.y1 - bounds.y0));
  const ox = (canvas.width - scale * (bounds.x1 - bounds.x0)) / 2;
  const oy = (canvas.height - scale * (bounds.y1 - bounds.y0)) / 2;
  function px(x) { return ox + (x - bounds.x0) * scale; }
  function py(y) { return canvas.height - oy - (y - bounds.y0) * scale; }

  // ---- drawing --------------------------------------------------------------------------
  function rgba(c) { return "rgba(" + c[0] + "," + c[1] + "," + c[2] + "," + c[3] + ")"; }
  const gridCache = new Map();
  function gridCanvas(key, g, colour) {
    if (gridCache.has(key)) return gridCache.get(key);
    const off = document.createElement("canvas");
    off.width = Math.max(1, g.w); off.height = Math.max(1, g.h);
    if (g.w && g.h) {
      const c = off.getContext("2d"), img = c.createImageData(g.w, g.h);
      const bin = atob(g.b64);
      for (let row = 0; row < g.h; row++) {
        for (let col = 0; col < g.w; col++) {
          const v = bin.charCodeAt(row * g.w + col), o = 4 * ((g.h - 1 - row) * g.w + col);
          const rgbaV = colour(v);
          img.data[o] = rgbaV[0]; img.data[o + 1] = rgbaV[1]; img.data[o + 2] = rgbaV[2]; img.data[o + 3] = rgbaV[3];
        }
      }
      c.putImageData(img, 0, 0);
    }
    gridCache.set(key, off);
    return off;
  }
  function mapColour(v) {
    if (v === 255) return [235, 235, 235, 255];
    return v >= 65 ? [120, 120, 120, 255] : [0, 0, 0, 0];
  }
  function costColour(v) {  // the heat map: free is clear, then yellow to dark red
    if (v === 255 || v === 0) return [0, 0, 0, 0];
    const s = Math.min(v, 100) / 100;
    return [255 - Math.round(75 * s), Math.round(230 * (1 - s)), Math.round(60 * (1 - s)), Math.round(90 + 140 * s)];
  }
  function drawGrid(key, g, colour) {
    if (!g || !g.w) return;
    const off = gridCanvas(key, g, colour);
    ctx.save();
    ctx.translate(px(g.pose[0]), py(g.pose[1]));
    ctx.rotate(-g.pose[2]);
    ctx.imageSmoothingEnabled = false;
    // the image's top row is the grid's last row: drawn upward from the origin
    ctx.drawImage(off, 0, -g.h * g.res * scale, g.w * g.res * scale, g.h * g.res * scale);
    ctx.restore();
  }
  function path(p, close) {
    ctx.beginPath();
    for (let k = 0; k + 1 < p.length; k += 2) {
      if (k === 0) ctx.moveTo(px(p[k]), py(p[k + 1])); else ctx.lineTo(px(p[k]), py(p[k + 1]));
    }
    if (close) ctx.closePath();
  }
  function drawShape(sh) {
    const colour = rgba(sh.c);
    ctx.fillStyle = colour; ctx.strokeStyle = colour;
    ctx.lineWidth = Math.max(1, (sh.w || 0.02) * scale);
    const p = sh.b ? Array.from(decodeCm(sh.b), (v) => v / 100) : sh.p;
    if (sh.k === "poly") { path(p, true); ctx.fill(); return; }
    if (sh.k === "line") { path(p, false); ctx.stroke(); return; }
    if (sh.k === "segs") {
      ctx.lineWidth = Math.max(1, Math.min(3, (sh.w || 0.02) * scale));
      ctx.beginPath();
      for (let k = 0; k + 3 < p.length; k += 4) { ctx.moveTo(px(p[k]), py(p[k + 1])); ctx.lineTo(px(p[k + 2]), py(p[k + 3])); }
      ctx.stroke(); return;
    }
    if (sh.k === "dots") {
      const r = Math.max(1.5, 0.5 * (sh.w || 0.05) * scale);
      for (let k = 0; k + 1 < p.length; k += 2) { ctx.beginPath(); ctx.arc(px(p[k]), py(p[k + 1]), r, 0, 2 * Math.PI); ctx.fill(); }
      return;
    }
    if (sh.k === "circle") { ctx.beginPath(); ctx.arc(px(p[0]), py(p[1]), Math.max(1, sh.w * scale), 0, 2 * Math.PI); ctx.fill(); return; }
    if (sh.k === "arrow") {
      ctx.lineWidth = Math.max(1, Math.min(3, (sh.w || 0.02) * scale));
      path(p, false); ctx.stroke();
      const a = Math.atan2(py(p[3]) - py(p[1]), px(p[2]) - px(p[0])), hx = px(p[2]), hy = py(p[3]);
      ctx.beginPath(); ctx.moveTo(hx, hy);
      ctx.lineTo(hx - 7 * Math.cos(a - 0.4), hy - 7 * Math.sin(a - 0.4));
      ctx.lineTo(hx - 7 * Math.cos(a + 0.4), hy - 7 * Math.sin(a + 0.4)); ctx.closePath(); ctx.fill();
      return;
    }
    if (sh.k === "text") {
      ctx.font = Math.max(9, Math.round((sh.w || 0.15) * scale)) + "px sans-serif";
      ctx.textAlign = "center"; ctx.textBaseline = "middle";
      ctx.fillText(sh.s || "", px(p[0]), py(p[1]));
    }
  }
  function drawScene(t) {
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#ffffff"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    const m = sample(streams.map, t);
    if (m.v) drawGrid("map" + m.i, m.v, mapColour);
    const cost = sample(streams.costmap, t);
    if (cost.v) drawGrid("cost" + cost.i, cost.v, costColour);
    const names = LAYERS.filter((ns) => markers[ns]).concat(Object.keys(markers).filter((ns) => !LAYERS.includes(ns)));
    names.forEach((ns) => {
      const s = sample(markers[ns], t);
      ctx.globalAlpha = ns === "cameras" ? 0.45 : 1.0;  // the frusta behind the rest
      if (s.v) s.v.forEach(drawShape);
      ctx.globalAlpha = 1.0;
    });
    const plan = sample(streams.plan, t);
    if (plan.v && plan.v.length >= 4) {
      ctx.setLineDash([6, 4]); ctx.strokeStyle = "#1565c0"; ctx.lineWidth = 2; path(plan.v, false); ctx.stroke(); ctx.setLineDash([]);
    }
    const virt = sample(streams.virtual, t);
    if (virt.v) {
      const cm = decodeCm(virt.v);
      ctx.fillStyle = "rgba(230, 81, 0, 0.55)";
      const r = Math.max(1, 0.025 * scale);
      for (let k = 0; k + 1 < cm.length; k += 2) ctx.fillRect(px(cm[k] / 100) - r, py(cm[k + 1] / 100) - r, 2 * r, 2 * r);
    }
    const persons = sample(streams.persons, t);
    if (persons.v) {
      persons.v.forEach(([id, b64]) => {
        const p = Array.from(decodeCm(b64), (v) => v / 100);
        ctx.fillStyle = PERSONS[id % PERSONS.length];
        for (let k = 0; k + 1 < p.length; k += 2) { ctx.beginPath(); ctx.arc(px(p[k]), py(p[k + 1]), 2.5, 0, 2 * Math.PI); ctx.fill(); }
        if (p.length >= 2) { ctx.font = "11px sans-serif"; ctx.textAlign = "left"; ctx.fillText("person " + id, px(p[0]) + 6, py(p[1]) - 6); }
      });
    }
    const robot = sample(streams.robot, t);
    if (robot.i >= 0) {
      const rp = streams.robot.v;
      ctx.strokeStyle = "#6a1b9a"; ctx.lineWidth = 1.5; ctx.beginPath();
      for (let k = 0; k <= robot.i; k++) { if (k === 0) ctx.moveTo(px(rp[k][0]), py(rp[k][1])); else ctx.lineTo(px(rp[k][0]), py(rp[k][1])); }
      ctx.stroke();
      const [x, y, yaw] = robot.v, r = T.robot_radius;
      ctx.fillStyle = ROBOT; ctx.beginPath(); ctx.arc(px(x), py(y), r * scale, 0, 2 * Math.PI); ctx.fill();
      ctx.strokeStyle = "#000000"; ctx.lineWidth = 2; ctx.beginPath();  // the heading, outside the footprint
      ctx.moveTo(px(x + (r + 0.02) * Math.cos(yaw)), py(y + (r + 0.02) * Math.sin(yaw)));
      ctx.lineTo(px(x + (r + 0.25) * Math.cos(yaw)), py(y + (r + 0.25) * Math.sin(yaw))); ctx.stroke();
    }
  }

  // ---- the tree -------------------------------------------------------------------------
  const SYM = T.symbols;
  function kindSymbol(kind, memory) {
    if (kind === "Sequence" || kind === "Selector") return SYM[kind.toLowerCase() + (memory ? "_with_memory" : "_without_memory")];
    return SYM[kind === "Parallel" ? "parallel" : kind === "Decorator" ? "decorator" : "behaviour"];
  }
  let shownTree = -1, items = [];
  function buildTree(s) {
    const root = $("tree");
    root.textContent = "";
    items = [];
    const lists = [];
    T.trees[s].nodes.forEach(([id, name, kind, depth, parent, memory], j) => {
      const li = document.createElement("li");
      li.dataset.id = id; li.dataset.index = j;
      const row = document.createElement("div"); row.className = "row";
      const mark = document.createElement("span"); mark.className = "mark";
      const toggle = document.createElement("span"); toggle.className = "toggle";
      const sym = document.createElement("span"); sym.className = "kind"; sym.textContent = kindSymbol(kind, memory) + " ";
      const label = document.createElement("span"); label.className = "name"; label.textContent = name;
      const status = document.createElement("span"); status.className = "status";
      const feedback = document.createElement("span"); feedback.className = "feedback";
      row.append(mark, toggle, sym, label, " ", status, feedback);
      li.append(row);
      (parent < 0 ? root : lists[parent]).append(li);
      if (T.trees[s].nodes.some((n) => n[4] === j)) {
        const ul = document.createElement("ul"); li.append(ul); lists[j] = ul;
        toggle.textContent = "\u25be";
        toggle.addEventListener("click", () => collapse(li, !li.classList.contains("collapsed")));
      }
      items.push({ li: li, mark: mark, status: status, feedback: feedback });
    });
    shownTree = s;
  }
  function showTree(i) {
    const s = i < 0 ? 0 : treeAt(i);
    if (s !== shownTree) buildTree(s);
    const ran = new Set(i < 0 ? [] : T.ran[i]);
    items.forEach((it, j) => {
      const [status, feedback] = i < 0 ? [T.statuses[0], ""] : nodeAt(s, j, i);
      it.li.dataset.status = status; it.li.dataset.feedback = feedback;
      it.li.classList.toggle("ran", ran.has(j));
      it.mark.textContent = ran.has(j) ? "*" : "";
      it.status.textContent = SYM[status];
      it.feedback.textContent = feedback ? "-- " + feedback : "";
    });
  }

  // ---- blackboard and events ----------------------------------------------------------------
  const keys = Object.keys(T.blackboard).sort();
  function showBlackboard(i) {
    const body = $("blackboard").tBodies[0];
    body.textContent = "";
    keys.forEach((key) => {
      const changes = T.blackboard[key];
      let found = -1;
      for (let k = 0; k < changes.length && changes[k][0] <= i; k++) found = k;
      if (found < 0) return;
      const tr = document.createElement("tr"), td0 = document.createElement("td"), td1 = document.createElement("td");
      td0.className = "key"; td0.textContent = key;
      const text = JSON.stringify(changes[found][1]);
      td1.textContent = text; tr.dataset.key = key; tr.dataset.value = text;
      if (changes[found][0] === i) tr.className = "changed";
      tr.append(td0, td1); body.append(tr);
    });
  }
  const eventItems = T.events.map((ev) => {
    const li = document.createElement("li");
    li.className = ev.kind; li.dataset.tick = ev.i;
    li.textContent = "[" + ev.t.toFixed(1) + " s] " + ev.text;
    li.addEventListener("click", () => { pause(); setIndex(gridIndex(ev.t)); });
    $("events").append(li);
    return li;
  });
  function showEvents(i) {
    let current = -1;
    T.events.forEach((ev, k) => { if (ev.i <= i) current = k; });
    eventItems.forEach((li, k) => li.classList.toggle("current", k === current));
  }

  // ---- time -----------------------------------------------------------------------------
  function setIndex(k) {
    index = Math.max(0, Math.min(grid.tick.length - 1, Math.round(k)));
    slider.value = String(index);
    const t = gridTime(index), i = grid.tick[index];
    drawScene(t);
    showTree(i);
    showBlackboard(i);
    showEvents(i);
    const clock = "t = " + t.toFixed(2) + " s";
    $("clock").textContent = i < 0 ? clock + " (before the first tick)"
      : clock + ", tick " + T.ticks.tick[i] + " of " + T.ticks.tick[T.ticks.tick.length - 1] + " (at "
        + T.ticks.time[i].toFixed(2) + " s), " + T.statuses[T.ticks.status[i]];
  }
  let playing = false, lastFrame = 0, playTime = 0;
  function frame(now) {
    if (!playing) return;
    playTime += (now - lastFrame) / 1000 * Number($("speed").value);
    lastFrame = now;
    const k = gridIndex(playTime);
    if (k !== index) setIndex(k);
    if (index >= grid.tick.length - 1) { pause(); return; }
    requestAnimationFrame(frame);
  }
  function play() {
    if (index >= grid.tick.length - 1) setIndex(0);
    playing = true; playTime = gridTime(index); lastFrame = performance.now();
    $("play").innerHTML = "&#10074;&#10074;";
    requestAnimationFrame(frame);
  }
  function pause() { playing = false; $("play").innerHTML = "&#9654;"; }
  $("play").addEventListener("click", () => (playing ? pause() : play()));
  slider.addEventListener("input", () => { pause(); setIndex(Number(slider.value)); });
  function collapse(li, collapsed) {
    li.classList.toggle("collapsed", collapsed);
    li.querySelector(".toggle").textContent = collapsed ? "\u25b8" : "\u25be";
  }
  $("expand").addEventListener("click", (e) => {
    e.preventDefault();
    document.querySelectorAll("#tree li.collapsed").forEach((li) => collapse(li, false));
  });
  $("collapse").addEventListener("click", (e) => {  // the subtrees of the nodes not running now
    e.preventDefault();
    document.querySelectorAll("#tree li").forEach((li) => {
      if (li.querySelector(":scope > ul")) collapse(li, li.dataset.status !== "RUNNING");
    });
  });

  // ---- the page -------------------------------------------------------------------------
  $("title").textContent = "anticipate view: " + T.run;
  document.title = "anticipate view: " + T.run;
  $("note").textContent = T.note || "";
  const legend = [["robot", ROBOT], ["robot's path", "#6a1b9a"], ["plan", "#1565c0"], ["virtual cloud", "rgb(230, 81, 0)"],
    ["cost map (low to high)", "linear-gradient(90deg, rgb(255,230,60), rgb(180,0,0))"], ["map", "rgb(120,120,120)"]];
  legend.forEach(([name, colour]) => {
    const span = document.createElement("span"); span.textContent = name; span.style.setProperty("--c", colour); $("legend").append(span);
  });
  slider.max = String(grid.tick.length - 1);
  const hash = /(?:^#|&)t=([0-9.eE+-]+)/.exec(location.hash);
  setIndex(hash ? gridIndex(Number(hash[1])) : 0);

  window.viewer = {
    setTime: (t) => setIndex(gridIndex(t)),
    setIndex: setIndex,
    index: () => index,
    time: () => gridTime(index),
    tick: () => { const i = grid.tick[index]; return i < 0 ? null : T.ticks.tick[i]; },
    scale: scale,
    toPixel: (x, y) => [px(x), py(y)],
    robotColour: ROBOT,
    play: play,
    pause: pause,
  };
})();
