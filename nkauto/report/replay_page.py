"""The replay page's HTML, CSS and JavaScript (no external resources): :mod:`.replay` fills in
``@@TITLE@@`` (escaped) and ``@@DATA@@`` (JSON with no ``<``).

Everything taken from the data is put into the page with ``textContent`` or attributes, never as
markup. The elements a test reads: ``#slider`` (one stop per frame), ``#readout`` (``data-tick``,
``data-t``), ``#rover`` (``data-x``, ``data-y``, ``data-yaw``: the true pose at the tick),
``.node`` (``data-path``, ``data-status``, ``data-feedback``) and ``body[data-ready="1"]``.
"""
from __future__ import annotations

PAGE = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@@TITLE@@</title>
<style>
  :root { --line: #d0d4d9; --muted: #5f6770; --accent: #1565c0; }
  * { box-sizing: border-box; }
  body { margin: 0; font: 14px/1.35 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d2327;
         background: #f6f7f9; }
  header { padding: 10px 16px 6px; background: #fff; border-bottom: 1px solid var(--line); }
  h1 { font-size: 18px; margin: 0 8px 0 0; display: inline; }
  h2 { font-size: 14px; margin: 0 0 6px; }
  h2 small { font-weight: normal; color: var(--muted); }
  .badge { display: inline-block; padding: 1px 8px; border-radius: 10px; font-size: 12px; font-weight: 600;
           vertical-align: 2px; background: #eee; }
  .badge.SUCCESS { background: #c8e6c9; color: #1b5e20; } .badge.FAILURE, .badge.UNSAFE { background: #ffcdd2;
    color: #b71c1c; }
  .badge.TIMEOUT { background: #ffe0b2; color: #e65100; }
  #facts { color: var(--muted); margin-left: 6px; }
  #notes { margin: 4px 0 0; padding-left: 18px; color: #8a4b00; font-size: 12px; }
  #controls { position: sticky; top: 0; z-index: 2; display: flex; gap: 8px; align-items: center; padding: 8px 16px;
              background: #fff; border-bottom: 1px solid var(--line); }
  #controls button { font: inherit; padding: 3px 10px; border: 1px solid #b8bec5; border-radius: 4px;
                     background: #f3f5f7; cursor: pointer; min-width: 36px; }
  #controls button:hover { background: #e6eaee; }
  #slider { flex: 1; min-width: 200px; accent-color: var(--accent); }
  #readout { font-variant-numeric: tabular-nums; white-space: nowrap; min-width: 230px; }
  main { display: grid; grid-template-columns: minmax(360px, 1fr) minmax(420px, 1.15fr); gap: 12px;
    padding: 12px 16px; }
  section, .panel { background: #fff; border: 1px solid var(--line); border-radius: 6px; padding: 10px; min-width: 0; }
  #right { display: flex; flex-direction: column; gap: 12px; background: none; border: 0; padding: 0; }
  #tree { font-size: 13px; max-height: calc(100vh - 190px); overflow: auto; }
  .node > .row { display: flex; align-items: baseline; gap: 5px; padding: 1px 4px; border-radius: 3px;
                 border-left: 4px solid transparent; white-space: nowrap; }
  .node > .kids { margin-left: 16px; border-left: 1px dotted #c5cad0; padding-left: 2px; }
  .node.collapsed > .kids { display: none; }
  .toggle { width: 14px; border: 0; background: none; padding: 0; cursor: pointer; color: var(--muted);
    font-size: 11px; }
  .toggle.none { visibility: hidden; }
  .glyph { width: 12px; text-align: center; font-weight: 700; }
  .tag { color: var(--muted); font-size: 11px; }
  .fb { color: #6a1b9a; font-style: italic; white-space: normal; }
  .node.active > .row { outline: 2px solid var(--accent); outline-offset: -1px; }
  .opt { font-weight: normal; font-size: 12px; margin-left: 8px; color: var(--muted); }
  #tree.hide-invalid .node[data-status="INVALID"] { display: none; }
  .mapbar { float: right; }
  .mapbar button { font-size: 11px; padding: 1px 6px; border: 1px solid #b8bec5; border-radius: 3px;
    background: #f3f5f7; cursor: pointer; }
  .legend span { display: inline-block; margin-right: 10px; font-size: 12px; }
  .legend i { display: inline-block; width: 11px; height: 11px; border-radius: 2px; margin-right: 3px;
    vertical-align: -1px; }
  #map { width: 100%; height: 420px; background: #fbfbfa; border: 1px solid #e3e5e8; border-radius: 4px;
    display: block; }
  #pose { font-size: 12px; color: var(--muted); margin-top: 4px; font-variant-numeric: tabular-nums; }
  table { border-collapse: collapse; width: 100%; font-size: 12px; }
  td, th { text-align: left; padding: 2px 6px; border-bottom: 1px solid #eef0f2; vertical-align: top; }
  td.v { font-family: ui-monospace, SFMono-Regular, Menlo, monospace; word-break: break-all; }
  tr.fresh td { background: #fff8c4; }
  #board-wrap, #events-wrap { max-height: 230px; overflow: auto; }
  #events { margin: 0; padding-left: 0; list-style: none; font-size: 12px; }
  #events li { padding: 2px 4px; border-bottom: 1px solid #eef0f2; }
  #events li.fresh { background: #fff8c4; }
  #events .k { font-weight: 600; margin: 0 4px; }
  .empty { color: var(--muted); font-style: italic; }
</style>
</head>
<body>
<header>
  <h1 id="title"></h1><span id="outcome" class="badge"></span><span id="facts"></span>
  <ul id="notes"></ul>
</header>
<div id="controls">
  <button id="play" title="play / pause (space)">&#9654;</button>
  <button id="back" title="previous frame (left arrow)">&#9664;&#9646;</button>
  <button id="fwd" title="next frame (right arrow)">&#9646;&#9654;</button>
  <input type="range" id="slider" min="0" max="0" step="1" value="0" aria-label="tick">
  <label>speed <select id="speed"><option value="2">2</option><option value="10">10</option>
    <option value="30" selected>30</option><option value="100">100</option></select> frames/s</label>
  <span id="readout"></span>
</div>
<main>
  <section id="tree-panel">
    <h2>Behaviour tree <small>at this tick</small>
      <button id="expand" class="toggle" style="width:auto">expand all</button>
      <button id="collapse" class="toggle" style="width:auto">collapse all</button>
      <label class="opt"><input type="checkbox" id="follow" checked> follow active</label>
      <label class="opt"><input type="checkbox" id="hide-invalid"> hide unticked</label></h2>
    <div class="legend" id="legend"></div>
    <div id="tree"></div>
  </section>
  <div id="right">
    <div class="panel"><h2>Map <small>true track up to this tick, the rover, its estimate (+); wheel: zoom,
      drag: pan</small>
      <span class="mapbar"><button id="view-run" type="button">the run</button>
      <button id="view-all" type="button">whole terrain</button></span></h2>
      <svg id="map" xmlns="http://www.w3.org/2000/svg"></svg><div id="pose"></div></div>
    <div class="panel"><h2>Blackboard <small>values at this tick (yellow: changed since the previous frame)</small></h2>
      <div id="board-wrap"><table id="board"></table></div></div>
    <div class="panel"><h2>Events <small>up to this tick, newest first</small></h2>
      <div id="events-wrap"><ol id="events"></ol></div></div>
  </div>
</main>
<script type="application/json" id="replay-data">@@DATA@@</script>
<script>
"use strict";
const D = JSON.parse(document.getElementById("replay-data").textContent);
const F = D.frames, NF = F.tick.length, NAMES = {S: "SUCCESS", F: "FAILURE", R: "RUNNING", I: "INVALID"};
const GLYPH = {S: "\u2714", F: "\u2718", R: "\u25cf", I: "\u2013"};
const SVGNS = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
function el(tag, cls, text) { const e = document.createElement(tag); if (cls) e.className = cls;
  if (text !== undefined && text !== null) e.textContent = text; return e; }
function sv(tag, attrs) { const e = document.createElementNS(SVGNS, tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]); return e; }
function fmt(v, d) { return v === null || v === undefined ? "\u2013" : v.toFixed(d); }
// the index of the first item (sorted by item[0]) whose tick is > t
function upto(items, t) { let lo = 0, hi = items.length; while (lo < hi) { const m = (lo + hi) >> 1;
  if (items[m][0] <= t) lo = m + 1; else hi = m; } return lo; }

// ---- header
$("title").textContent = "nkauto replay: " + D.mission;
if (D.outcome) { $("outcome").textContent = D.outcome; $("outcome").classList.add(D.outcome); }
else $("outcome").style.display = "none";
$("facts").textContent = (D.seed !== null && D.seed !== undefined ? "seed " + D.seed + " \u00b7 " : "") +
  D.ticks_total + " ticks, " + NF + " frames \u00b7 telemetry schema " + D.schema;
for (const n of D.notes) $("notes").appendChild(el("li", null, n));
for (const s of ["R", "S", "F", "I"]) { const sp = el("span"); const i = el("i");
  i.style.background = D.colours[s][0]; i.style.border = "1px solid " + D.colours[s][1];
  sp.appendChild(i); sp.appendChild(document.createTextNode(NAMES[s].toLowerCase())); $("legend").appendChild(sp); }

// ---- the tree: nested rows, collapsible
const rows = [], byPath = new Map();
(function buildTree() {
  const holder = new Map();
  D.nodes.forEach((n, i) => {
    const [path, name, kind, level, role] = n;
    const node = el("div", "node"); node.dataset.path = path; node.dataset.index = i; node.dataset.status = "INVALID";
    const row = el("div", "row");
    const tg = el("button", "toggle none", "\u25be"); tg.type = "button";
    tg.addEventListener("click", () => { node.classList.toggle("collapsed");
      tg.textContent = node.classList.contains("collapsed") ? "\u25b8" : "\u25be"; });
    const glyph = el("span", "glyph", GLYPH.I), label = el("span", "name", name);
    label.title = path;
    const tag = el("span", "tag", [level, role || kind].filter(Boolean).join(", "));
    const fb = el("span", "fb");
    row.append(tg, glyph, label, tag, fb);
    const kids = el("div", "kids");
    node.append(row, kids);
    const cut = path.lastIndexOf("/"), parent = cut > 0 ? holder.get(path.slice(0, cut)) : undefined;
    if (parent) { parent.kids.appendChild(node); parent.toggle.classList.remove("none"); }
    else $("tree").appendChild(node);
    const r = {node, row, glyph, fb, kids, toggle: tg, status: null, msg: null};
    holder.set(path, r); rows.push(r); byPath.set(path, r);
  });
})();
$("expand").onclick = () => rows.forEach(r => { r.node.classList.remove("collapsed");
  r.toggle.textContent = "\u25be"; });
$("collapse").onclick = () => rows.forEach(r => { if (!r.toggle.classList.contains("none")) {
  r.node.classList.add("collapsed"); r.toggle.textContent = "\u25b8"; } });

// ---- the map
const map = $("map"), M = D.map;
let ext;   // [x0, x1, y0, y1] of what is drawn
const views = {};
let u = 1;
let view;
function setView(v) { view = v.slice(); map.setAttribute("viewBox", view.join(" ")); }
(function buildMap() {
  const xs = F.x.filter(v => v !== null), ys = F.y.filter(v => v !== null);
  if (M) ext = M.extent.slice();
  else ext = xs.length ? [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)] : [-1, 1, -1, 1];
  const box = (b) => { const pad = Math.max(0.2, 0.06 * Math.max(b[1] - b[0], b[3] - b[2]));
    return [b[0] - pad, -(b[3] + pad), b[1] - b[0] + 2 * pad, b[3] - b[2] + 2 * pad]; };
  // "the run": the track, the sites and the lander; "whole terrain": the terrain's extent
  const bx = xs.slice(), by = ys.slice();
  if (M) { for (const n in M.sites) { bx.push(M.sites[n][0]); by.push(M.sites[n][1]); }
    bx.push(M.lander[0] - M.lander[2], M.lander[0] + M.lander[2]); by.push(M.lander[1] - M.lander[2],
      M.lander[1] + M.lander[2]); }
  views.run = bx.length ? box([Math.min(...bx), Math.max(...bx), Math.min(...by), Math.max(...by)]) : box(ext);
  views.all = box(ext);
  setView(views.run);
  map.setAttribute("preserveAspectRatio", "xMidYMid meet");
  u = Math.max(views.run[2], views.run[3]) / 100;   // one hundredth of the run's view, for sizes
  const pts = (p) => p.map(q => q[0] + "," + (-q[1])).join(" ");
  const g = (id) => { const e = sv("g", {id}); map.appendChild(e); return e; };
  const base = g("layer-terrain");
  if (M) {
    base.appendChild(sv("rect", {x: ext[0], y: -ext[3], width: ext[1] - ext[0], height: ext[3] - ext[2],
      fill: "#efe6d6", stroke: "#b9a98c", "stroke-width": 1, "vector-effect": "non-scaling-stroke"}));
    for (const [name, poly] of M.soils) { const p = sv("polygon", {points: pts(poly), fill: "#d9c9a3",
      "fill-opacity": 0.7, stroke: "#a48d5c", "stroke-dasharray": "4 3", "stroke-width": 1,
      "vector-effect": "non-scaling-stroke"}); const t = sv("title", {}); t.textContent = "soil " + name;
      p.appendChild(t); base.appendChild(p); }
    for (const poly of M.rocks) base.appendChild(sv("polygon", {points: pts(poly), fill: "#8d8a86",
      stroke: "#5d5955", "stroke-width": 0.5, "vector-effect": "non-scaling-stroke"}));
    const [lx, ly, lr] = M.lander;
    base.appendChild(sv("circle", {cx: lx, cy: -ly, r: lr, fill: "#cfd8dc", stroke: "#455a64", "stroke-width": 1.5,
      "vector-effect": "non-scaling-stroke"}));
    const lt = sv("text", {x: lx, y: -ly + lr + 3 * u, "font-size": 2.6 * u, "text-anchor": "middle", fill: "#37474f"});
    lt.textContent = "lander"; base.appendChild(lt);
    if (M.anchor) base.appendChild(sv("circle", {cx: M.anchor[0], cy: -M.anchor[1], r: 0.8 * u, fill: "#f9a825"}));
  }
  const plans = g("layer-plans");
  for (const p of D.plans || []) if (p.length > 1) plans.appendChild(sv("polyline", {points: pts(p), fill: "none",
    stroke: "#1e88e5", "stroke-width": 1.2, "stroke-dasharray": "5 4", "vector-effect": "non-scaling-stroke",
      opacity: 0.7}));
  const sites = g("layer-sites");
  if (M) for (const name in M.sites) { const [x, y] = M.sites[name];
    const c = sv("circle", {cx: x, cy: -y, r: 1.3 * u, class: "site", "data-site": name, fill: "#e53935",
      stroke: "#fff", "stroke-width": 1, "vector-effect": "non-scaling-stroke"});
    const t = sv("text", {x: x + 1.8 * u, y: -y - 1.2 * u, "font-size": 3.2 * u, fill: "#263238", "font-weight": 600});
    t.textContent = name; sites.append(c, t); }
  g("layer-track").appendChild(sv("polyline", {id: "track", points: "", fill: "none", stroke: "#e64a19",
    "stroke-width": 2, "stroke-linejoin": "round", "vector-effect": "non-scaling-stroke"}));
  const est = sv("path", {id: "estimate", d: "", stroke: "#6a1b9a", "stroke-width": 1.5, fill: "none",
    "vector-effect": "non-scaling-stroke"});
  map.appendChild(est);
  const L = M ? M.rover.length_m : 2 * u, W = M ? M.rover.width_m : 1.4 * u;
  const rover = sv("g", {id: "rover"});
  rover.appendChild(sv("rect", {x: -L / 2, y: -W / 2, width: L, height: W, rx: Math.min(L, W) * 0.15,
    fill: "#ffca28", stroke: "#5d4037", "stroke-width": 1.5, "vector-effect": "non-scaling-stroke"}));
  rover.appendChild(sv("path", {d: `M ${L / 2} 0 L ${L / 10} ${-W / 3} L ${L / 10} ${W / 3} Z`, fill: "#5d4037"}));
  map.appendChild(rover);
})();
$("view-run").onclick = () => setView(views.run);
$("view-all").onclick = () => setView(views.all);
map.addEventListener("wheel", (e) => { e.preventDefault();
  const r = map.getBoundingClientRect(), k = e.deltaY > 0 ? 1.2 : 1 / 1.2;
  const s = Math.max(view[2] / r.width, view[3] / r.height);   // world units per pixel (meet)
  const cx = view[0] + view[2] / 2 + (e.clientX - r.left - r.width / 2) * s;
  const cy = view[1] + view[3] / 2 + (e.clientY - r.top - r.height / 2) * s;
  setView([cx - (cx - view[0]) * k, cy - (cy - view[1]) * k, view[2] * k, view[3] * k]); }, {passive: false});
let drag = null;
map.addEventListener("mousedown", (e) => { drag = [e.clientX, e.clientY, view.slice()]; });
window.addEventListener("mouseup", () => { drag = null; });
window.addEventListener("mousemove", (e) => { if (!drag) return; const r = map.getBoundingClientRect();
  const s = Math.max(drag[2][2] / r.width, drag[2][3] / r.height);
  setView([drag[2][0] - (e.clientX - drag[0]) * s, drag[2][1] - (e.clientY - drag[1]) * s, drag[2][2], drag[2][3]]); });
$("hide-invalid").onchange = () => $("tree").classList.toggle("hide-invalid", $("hide-invalid").checked);
const reachedAt = {};   // site -> tick it was reached
for (const [tick, , kind, detail] of D.events) if (kind === "site_reached") {
  const site = detail.split(" ")[0]; if (!(site in reachedAt)) reachedAt[site] = tick; }

// ---- state at a frame (forward moves apply only what is new)
const status = new Array(D.nodes.length).fill("I"), message = new Array(D.nodes.length).fill("");
const boardVal = new Map();   // key index -> [value, tick]
let applied = {tick: -Infinity, trans: 0, fb: 0, board: 0};
function stateAt(t) {
  if (t < applied.tick) { status.fill("I"); message.fill(""); boardVal.clear(); applied = {tick: -Infinity,
    trans: 0, fb: 0, board: 0}; }
  for (const end = upto(D.trans, t); applied.trans < end; applied.trans++) { const [, n,
    s] = D.trans[applied.trans]; status[n] = s; }
  if (D.feedback) for (const end = upto(D.feedback, t); applied.fb < end; applied.fb++) {
    const [, n, m] = D.feedback[applied.fb]; message[n] = m; }
  if (D.board) for (const end = upto(D.board, t); applied.board < end; applied.board++) {
    const [tk, k, v] = D.board[applied.board]; if (v === null) boardVal.delete(k); else boardVal.set(k, [v, tk]); }
  applied.tick = t;
}

let frame = 0, timer = null;
const slider = $("slider");
slider.max = NF - 1;
function show(i) {
  frame = Math.max(0, Math.min(NF - 1, i | 0));
  if (String(slider.value) !== String(frame)) slider.value = frame;
  const t = F.tick[frame], prev = frame > 0 ? F.tick[frame - 1] : -Infinity;
  stateAt(t);
  const act = F.act[frame];
  rows.forEach((r, n) => {
    const s = status[n];
    if (r.status !== s) { r.status = s; r.node.dataset.status = NAMES[s]; r.glyph.textContent = GLYPH[s];
      r.row.style.background = D.colours[s][0]; r.row.style.borderLeftColor = D.colours[s][1];
        r.glyph.style.color = D.colours[s][1]; }
    if (r.msg !== message[n]) { r.msg = message[n]; r.fb.textContent = message[n];
      r.node.dataset.feedback = message[n]; }
    r.node.classList.toggle("active", n === act);
  });
  if (act >= 0 && $("follow").checked) {   // open the way to the active node and scroll it into view
    for (let p = rows[act].node.parentElement; p && p.id !== "tree"; p = p.parentElement)
      if (p.classList.contains("node") && p.classList.contains("collapsed")) {
        p.classList.remove("collapsed"); byPath.get(p.dataset.path).toggle.textContent = "\u25be"; }
    const box = $("tree").getBoundingClientRect(), at = rows[act].row.getBoundingClientRect();
    if (at.top < box.top || at.bottom > box.bottom) $("tree").scrollTop += at.top - box.top - box.height / 3;
  }
  const ro = $("readout");
  ro.dataset.tick = t; ro.dataset.t = F.t[frame]; ro.dataset.frame = frame;
  ro.textContent = `tick ${t} \u00b7 t = ${fmt(F.t[frame], 1)} s \u00b7 tree ${NAMES[F.st[frame]]}`;
  // map: track up to here, rover, estimate
  const p = [];
  for (let k = 0; k <= frame; k++) if (F.x[k] !== null) p.push(F.x[k] + "," + (-F.y[k]));
  $("track").setAttribute("points", p.join(" "));
  const x = F.x[frame], y = F.y[frame], yaw = F.yaw[frame], rover = $("rover");
  if (x !== null) { rover.setAttribute("transform", `translate(${x} ${-y}) rotate(${-(yaw || 0) * 180 / Math.PI})`);
    rover.style.display = ""; } else rover.style.display = "none";
  rover.dataset.x = x; rover.dataset.y = y; rover.dataset.yaw = yaw;
  const ex = F.ex[frame], ey = F.ey[frame], s = 1.5 * u;
  $("estimate").setAttribute("d", ex === null ? "" : `M ${ex - s} ${-ey} H ${ex + s} M ${ex} ${-ey - s} V ${-ey + s}`);
  const deg = yaw === null ? "\u2013" : (yaw * 180 / Math.PI).toFixed(1);
  $("pose").textContent = `true x ${fmt(x, 3)} m, y ${fmt(y, 3)} m, yaw ${deg}\u00b0` +
    (ex === null ? " \u00b7 no estimate" : ` \u00b7 estimate x ${fmt(ex, 3)}, y ${fmt(ey, 3)}`) +
    (act >= 0 ? " \u00b7 active: " + D.nodes[act][0] : "");
  for (const c of map.querySelectorAll(".site")) { const at = reachedAt[c.dataset.site];
    const done = at !== undefined && at <= t; c.setAttribute("fill", done ? "#43a047" : "#e53935");
      c.dataset.reached = done ? "1" : "0"; }
  // blackboard
  const tb = $("board"); tb.textContent = "";
  if (D.board === null) tb.appendChild(el("caption", "empty", "not recorded in this telemetry"));
  else if (boardVal.size === 0) tb.appendChild(el("caption", "empty", "empty at this tick"));
  else { const h = el("tr"); h.append(el("th", null, "key"), el("th", null, "value"), el("th", null,
    "since tick")); tb.appendChild(h);
    [...boardVal.keys()].sort((a, b) => D.keys[a] < D.keys[b] ? -1 : 1).forEach(k => { const [v, tk] = boardVal.get(k);
      const tr = el("tr", tk > prev ? "fresh" : ""); tr.dataset.key = D.keys[k];
      tr.append(el("td", null, D.keys[k]), el("td", "v", v), el("td", null, String(tk))); tb.appendChild(tr); }); }
  // events
  const ol = $("events"); ol.textContent = "";
  const end = upto(D.events, t), first = Math.max(0, end - 300);
  if (end === 0) ol.appendChild(el("li", "empty", "none yet"));
  for (let k = end - 1; k >= first; k--) { const [tk, ts, kind, detail] = D.events[k];
    const li = el("li", tk > prev ? "fresh" : ""); li.append(el("span", null, `t=${ts.toFixed(1)} s`),
      el("span", "k", kind),
      document.createTextNode(detail)); ol.appendChild(li); }
  if (first > 0) ol.appendChild(el("li", "empty", `\u2026 ${first} earlier`));
}
function pause() { if (timer) { clearInterval(timer); timer = null; } $("play").innerHTML = "&#9654;"; }
function play() { if (frame >= NF - 1) show(0); pause();
  timer = setInterval(() => { if (frame >= NF - 1) pause(); else show(frame + 1); }, 1000 / Number($("speed").value));
  $("play").innerHTML = "&#10074;&#10074;"; }
$("play").onclick = () => timer ? pause() : play();
$("speed").onchange = () => { if (timer) play(); };
$("back").onclick = () => { pause(); show(frame - 1); };
$("fwd").onclick = () => { pause(); show(frame + 1); };
slider.addEventListener("input", () => show(Number(slider.value)));
document.addEventListener("keydown", (e) => {
  if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT") return;
  if (e.key === " ") { e.preventDefault(); timer ? pause() : play(); }
  else if (e.key === "ArrowRight") { pause(); show(frame + 1); } else if (e.key === "ArrowLeft") { pause();
    show(frame - 1); }
});
show(0);
document.body.dataset.ready = "1";
</script>
</body>
</html>
"""
