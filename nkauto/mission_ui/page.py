"""The Mission Interface page: one HTML document with its CSS and JavaScript inline (the ground
station is offline: no CDN, no external files). Kept in a module so it ships with the package.

Stable element ids (the tests drive them): ``#map`` (the SVG map), ``#add-site`` (toggles "add"
mode: a click on the map adds a site), ``#new-name`` (optional name for the next site; default
S01, S02, ...), ``#show-rog``, ``#show-texture``, ``#site-list`` (a row ``#site-row-NAME`` per
site with ``.site-name``, ``.site-x``, ``.site-y``, ``.site-priority``, ``.site-comment``,
``.site-zone``, ``.site-remove``), ``#plan``, ``#tether``, ``#plan-result``, ``#save``, ``#status``
(``data-state`` is ``ok``, ``error`` or ``busy``), ``#references``. A site on the map is
``#site-NAME`` (drag it to move it); planned legs are ``#layer-paths .leg``.

The server puts its secret token in place of ``__NKAUTO_TOKEN__`` (a ``<meta>`` in the head);
the page sends it as ``X-NKAuto-Token`` with every request, which the server requires on a POST.
"""
from __future__ import annotations

#: where the server puts its secret token
TOKEN_PLACEHOLDER = "__NKAUTO_TOKEN__"

PAGE_HTML = r"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="nkauto-token" content="__NKAUTO_TOKEN__">
<title>nkauto Mission Interface</title>
<style>
  body { font: 14px/1.35 system-ui, sans-serif; margin: 0; color: #222; background: #f4f2ee; }
  header { padding: 6px 12px; background: #33302b; color: #f4f2ee; display: flex; gap: 16px; align-items: baseline; }
  header h1 { font-size: 17px; margin: 0; }
  header #file { opacity: .75; }
  #toolbar { padding: 6px 12px; display: flex; gap: 10px; align-items: center; flex-wrap: wrap;
             border-bottom: 1px solid #ccc; background: #fff; }
  button { font: inherit; padding: 3px 10px; border: 1px solid #888; border-radius: 4px; background: #f7f7f7; cursor: pointer; }
  button.on { background: #2c6e2f; color: #fff; border-color: #2c6e2f; }
  button:disabled { opacity: .45; cursor: default; }
  #status { margin-left: auto; max-width: 60%; }
  #status[data-state=error] { color: #b00; font-weight: 600; }
  #status[data-state=ok] { color: #1d6a22; }
  #status[data-state=busy] { color: #555; }
  #main { display: flex; gap: 12px; padding: 10px 12px; align-items: flex-start; }
  #map-wrap { position: relative; flex: 0 0 auto; }
  #map { display: block; background: #777; box-shadow: 0 1px 4px rgba(0,0,0,.35); user-select: none; }
  #map.adding { cursor: crosshair; }
  #cursor { font: 12px monospace; color: #444; height: 16px; }
  #side { flex: 1 1 auto; min-width: 380px; }
  table { border-collapse: collapse; width: 100%; background: #fff; }
  th, td { border-bottom: 1px solid #ddd; padding: 2px 4px; text-align: left; font-size: 13px; }
  td input { font: inherit; width: 100%; box-sizing: border-box; }
  td input.site-priority { width: 4.2em; }
  td.num { font-family: monospace; text-align: right; white-space: nowrap; }
  tr.selected { background: #fff4c4; }
  .zone { padding: 0 5px; border-radius: 3px; font-size: 12px; }
  .zone-green { background: #cfe9cf; } .zone-orange { background: #ffd9a0; }
  .zone-red { background: #f4b3b3; } .zone-unseen { background: #ddd; }
  #tether { margin: 4px 0 8px; font-weight: 600; }
  #plan-result { margin-top: 8px; font-size: 13px; }
  #plan-result pre { background: #fff; padding: 6px; overflow-x: auto; }
  #references { margin-top: 10px; font-size: 13px; color: #444; }
  #map circle, #map polygon, #map polyline, #map path, #map rect { vector-effect: non-scaling-stroke; }
  .site circle { stroke: #fff; stroke-width: 2; cursor: grab; }
  .site text { font-family: sans-serif; font-weight: bold; fill: #fff; paint-order: stroke; stroke: #000; pointer-events: none; }
  .site.selected circle { stroke: #ffe24a; stroke-width: 3; }
  .leg { fill: none; stroke: #1747c4; stroke-width: 3; stroke-linejoin: round; opacity: .9; }
  .rock { fill: rgba(40,35,30,.55); stroke: #222; stroke-width: 1; }
  .soil { fill: none; stroke: #7a4d12; stroke-width: 1.5; stroke-dasharray: 5 3; }
  .range { fill: none; stroke: #fff; stroke-width: 2; stroke-dasharray: 8 5; }
  .ref { stroke: #000; stroke-width: 1.5; }
  .reflabel { font-family: sans-serif; fill: #fff; paint-order: stroke; stroke: #000; pointer-events: none; }
</style>
</head>
<body>
<header><h1 id="title">Mission Interface</h1><span id="file"></span><span id="description"></span></header>
<div id="toolbar">
  <button id="add-site" type="button" title="then click on the map">Add site</button>
  <input id="new-name" size="10" placeholder="name (S01…)" title="name of the next site (letters, digits, _)">
  <label><input type="checkbox" id="show-rog" checked> Red-Orange-Green</label>
  <label><input type="checkbox" id="show-texture" checked> texture</label>
  <button id="plan" type="button">Plan</button>
  <button id="save" type="button">Save</button>
  <span id="status" role="status" data-state="busy">loading…</span>
</div>
<div id="main">
  <div id="map-wrap">
    <svg id="map" xmlns="http://www.w3.org/2000/svg" preserveAspectRatio="none">
      <image id="terrain" x="0" y="0" preserveAspectRatio="none"></image>
      <g id="layer-world"></g><g id="layer-refs"></g><g id="layer-paths"></g><g id="layer-sites"></g>
    </svg>
    <div id="cursor"></div>
  </div>
  <div id="side">
    <div id="tether"></div>
    <table id="site-list">
      <thead><tr><th>site</th><th>x m</th><th>y m</th><th>priority</th><th>comment</th><th>zone</th><th>plan</th><th></th></tr></thead>
      <tbody></tbody>
    </table>
    <div id="plan-result"></div>
    <div id="references"></div>
  </div>
</div>
<script>
"use strict";
const NS = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
const st = { u: 1, m: null, sites: [], adding: false, drag: null, moved: false, selected: null, dirty: false, plan: null };

function setStatus(text, state) { const s = $("status"); s.textContent = text; s.dataset.state = state || "ok"; }
function el(tag, attrs, parent) {
  const e = document.createElementNS(NS, tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  if (parent) parent.appendChild(e);
  return e;
}
// world (metres, y up) <-> map units (image pixels, y down)
function toMap(x, y) {
  const [x0, x1, y0, y1] = st.m.extent, [w, h] = st.m.image_px;
  return [(x - x0) / (x1 - x0) * w, (y1 - y) / (y1 - y0) * h];
}
function toWorld(px, py) {
  const [x0, x1, y0, y1] = st.m.extent, [w, h] = st.m.image_px;
  return [x0 + px / w * (x1 - x0), y1 - py / h * (y1 - y0)];
}
function metres(d) { return d * st.m.image_px[0] / (st.m.extent[1] - st.m.extent[0]); }
function eventWorld(evt) {
  const svg = $("map"), pt = svg.createSVGPoint();
  pt.x = evt.clientX; pt.y = evt.clientY;
  const p = pt.matrixTransform(svg.getScreenCTM().inverse());
  return toWorld(p.x, p.y);
}
function r3(v) { return Math.round(v * 1000) / 1000; }

const TOKEN = document.querySelector('meta[name="nkauto-token"]').content;
async function api(method, path, body) {
  // every request carries the server's secret (it is in this page only): a POST without it is refused
  const opt = { method, headers: { "X-NKAuto-Token": TOKEN } };
  if (body !== undefined) { opt.headers["Content-Type"] = "application/json"; opt.body = JSON.stringify(body); }
  const res = await fetch(path, opt);
  let data = null;
  try { data = await res.json(); } catch (e) { data = { ok: false, error: res.status + " " + res.statusText }; }
  if (!res.ok) throw new Error(data.error || (res.status + " " + res.statusText));
  return data;
}

function layout() {
  const svg = $("map"), [w, h] = st.m.image_px;
  const avail = Math.max(320, Math.min(window.innerWidth - 470, (window.innerHeight - 110) * w / h));
  svg.setAttribute("viewBox", `0 0 ${w} ${h}`);
  svg.style.width = Math.round(avail) + "px";
  svg.style.height = Math.round(avail * h / w) + "px";
  st.u = w / Math.round(avail);  // map units per CSS pixel: markers and labels keep their screen size
  const img = $("terrain");
  img.setAttribute("width", w); img.setAttribute("height", h);
}
function terrainUrl() {
  return `/api/terrain.png?rog=${$("show-rog").checked ? 1 : 0}&texture=${$("show-texture").checked ? 1 : 0}`;
}
function drawWorld() {
  const g = $("layer-world"); g.textContent = "";
  for (const s of st.m.soils) el("polygon", { class: "soil", points: s.polygon_m.map(p => toMap(p[0], p[1]).join(",")).join(" ") }, g);
  for (const r of st.m.rocks) el("polygon", { class: "rock", points: r.map(p => toMap(p[0], p[1]).join(",")).join(" ") }, g);
  const refs = $("layer-refs"); refs.textContent = "";
  const [ax, ay] = toMap(...st.m.tether.anchor_m);
  el("circle", { class: "range", id: "tether-range", cx: ax, cy: ay, r: metres(st.m.tether.budget_m) }, refs);
  const [lx, ly] = toMap(...st.m.lander.position_m);
  el("circle", { class: "ref", id: "ref-lander", cx: lx, cy: ly, r: metres(st.m.lander.radius_m), fill: "rgba(200,200,215,.85)" }, refs);
  const u = st.u;
  el("path", { class: "ref", id: "ref-imaging-head", d: `M${lx},${ly - 9 * u} L${lx + 8 * u},${ly + 6 * u} L${lx - 8 * u},${ly + 6 * u} Z`, fill: "#ffd23f" }, refs);
  el("rect", { class: "ref", id: "ref-anchor", x: ax - 4 * u, y: ay - 4 * u, width: 8 * u, height: 8 * u, fill: "#e040fb" }, refs);
  const rs = st.m.rover_start, [rx, ry] = toMap(...rs.position_m), a = rs.heading_deg * Math.PI / 180, L = 16 * u, B = 7 * u;
  el("path", { class: "ref", id: "ref-rover-start", fill: "#40c4ff",
               d: `M${rx + L * Math.cos(a)},${ry - L * Math.sin(a)} L${rx + B * Math.cos(a + 2.3)},${ry - B * Math.sin(a + 2.3)} L${rx + B * Math.cos(a - 2.3)},${ry - B * Math.sin(a - 2.3)} Z` }, refs);
  const t = el("text", { class: "reflabel", x: lx - 60 * u, y: ly - metres(st.m.lander.radius_m) - 6 * u, "font-size": 12 * u, "stroke-width": 3 * u }, refs);
  t.textContent = "lander, Imaging Head";
  const lines = st.m.references.map(r => `${r.name}: (${r.position_m.map(v => v.toFixed(2)).join(", ")}) m` +
      (r.radius_m !== undefined ? `, radius ${r.radius_m.toFixed(2)} m` : "") +
      (r.height_m !== undefined ? `, ${r.height_m.toFixed(2)} m high` : "") +
      (r.heading_deg !== undefined ? `, heading ${r.heading_deg.toFixed(1)}°` : ""));
  $("references").innerHTML = "<b>Points of reference</b> (triangle: Imaging Head, square: tether anchor, arrow: rover start, dashed circle: tether range " +
      st.m.tether.budget_m.toFixed(1) + " m)<br>" + lines.map(esc).join("<br>") + "<br><i>" + esc(st.m.references_note) + "</i>";
}
function esc(s) { return String(s).replace(/[&<>"']/g, c => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c])); }

function drawSites() {
  const g = $("layer-sites"); g.textContent = "";
  const r = Math.max(metres(0.12), 7 * st.u);
  const colours = { 1: "#d81b60", 2: "#8e24aa", 3: "#3949ab" };
  for (const s of st.sites) {
    const [px, py] = toMap(...s.position_m);
    const grp = el("g", { class: "site" + (st.selected === s ? " selected" : ""), id: "site-" + s.name, "data-name": s.name }, g);
    el("circle", { cx: px, cy: py, r: r, fill: colours[s.priority] || "#546e7a" }, grp);
    const t = el("text", { x: px + r + 3 * st.u, y: py + 4.5 * st.u, "font-size": 13 * st.u, "stroke-width": 3 * st.u }, grp);
    t.textContent = s.name;
    grp.addEventListener("mousedown", (evt) => { if (st.adding) return; evt.preventDefault(); evt.stopPropagation();
                                                 st.drag = s; st.moved = false; select(s); });
  }
}
function zoneCell(s) { const z = s.zone || "?"; return `<span class="zone zone-${esc(z)}">${esc(z)}</span>`; }
function drawList() {
  const tb = $("site-list").tBodies[0]; tb.textContent = "";
  for (const s of st.sites) {
    const tr = document.createElement("tr");
    tr.id = "site-row-" + s.name; tr.dataset.name = s.name;
    if (st.selected === s) tr.className = "selected";
    tr.innerHTML = `<td><input class="site-name" value="${esc(s.name)}"></td>
      <td class="num site-x">${s.position_m[0].toFixed(3)}</td><td class="num site-y">${s.position_m[1].toFixed(3)}</td>
      <td><input class="site-priority" type="number" step="1" value="${s.priority}"></td>
      <td><input class="site-comment" value="${esc(s.comment)}"></td>
      <td class="site-zone">${zoneCell(s)}</td><td class="site-inplan">${s.in_plan ? "✓" : ""}</td>
      <td><button type="button" class="site-remove" title="remove this site">✕</button></td>`;
    tr.querySelector(".site-name").addEventListener("change", (e) => {
      const v = e.target.value.trim();
      if (!/^[A-Za-z_][A-Za-z0-9_]*$/.test(v)) { setStatus(`site name '${v}': letters, digits and _, not starting with a digit`, "error"); e.target.value = s.name; return; }
      if (st.sites.some(o => o !== s && o.name === v)) { setStatus(`site name '${v}' is taken`, "error"); e.target.value = s.name; return; }
      s.name = v; changed(); redraw();
    });
    tr.querySelector(".site-priority").addEventListener("input", (e) => {
      const v = Number(e.target.value);
      if (Number.isInteger(v)) { s.priority = v; changed(); drawSites(); }
    });
    tr.querySelector(".site-comment").addEventListener("input", (e) => { s.comment = e.target.value; changed(); });
    tr.querySelector(".site-remove").addEventListener("click", () => {
      st.sites = st.sites.filter(o => o !== s); if (st.selected === s) st.selected = null;
      changed(s.in_plan ? `removed ${s.name} (the mission's plan names it: remove it from the plan too or the save is refused)` : `removed ${s.name}`);
      redraw();
    });
    tr.addEventListener("click", () => { if (st.selected !== s) { select(s); } });
    tb.appendChild(tr);
  }
}
function select(s) {
  st.selected = s;
  for (const g of document.querySelectorAll(".site")) g.classList.toggle("selected", g.dataset.name === s.name);
  for (const tr of $("site-list").tBodies[0].rows) tr.classList.toggle("selected", tr.dataset.name === s.name);
}
function redraw() { drawSites(); drawList(); }
function changed(msg) {
  st.dirty = true;
  if (st.plan) { $("layer-paths").textContent = ""; st.plan = null; $("plan-result").textContent = "plan out of date: press Plan"; }
  setStatus(msg || "unsaved changes", "busy");
}
function showTether() {
  const b = st.m.tether.budget_m, [x0, x1, y0, y1] = st.m.extent, [ax, ay] = st.m.tether.anchor_m;
  const far = Math.max(...[[x0, y0], [x0, y1], [x1, y0], [x1, y1]].map(([x, y]) => Math.hypot(x - ax, y - ay)));
  const range = far <= b ? "; the whole map is within the tether range" : "; dashed circle: tether range";
  $("tether").textContent = (st.plan
    ? `tether used ${st.plan.used_m.toFixed(2)} of ${b.toFixed(2)} m (${st.plan.left_m.toFixed(2)} m left)`
    : `tether budget ${b.toFixed(2)} m (press Plan for the tether used)`) + range;
}
async function refreshZones(list) {
  if (!list.length) return;
  try {
    const z = await api("POST", "/api/zones", { points: list.map(s => s.position_m) });
    list.forEach((s, k) => { s.zone = z.zones[k]; });
    drawList();
  } catch (e) { setStatus("zones: " + e.message, "error"); }
}
function nextName() {
  const typed = $("new-name").value.trim();
  if (typed) return typed;
  for (let k = 1; ; k++) { const n = "S" + String(k).padStart(2, "0"); if (!st.sites.some(s => s.name === n)) return n; }
}
function siteOut(s) { return { name: s.name, was: s.was, position_m: s.position_m, priority: s.priority, comment: s.comment }; }

function mapEvents() {
  const svg = $("map");
  svg.addEventListener("click", (evt) => {
    if (!st.adding || st.moved) { st.moved = false; return; }
    const [x, y] = eventWorld(evt), name = nextName();
    if (!/^[A-Za-z_][A-Za-z0-9_]*$/.test(name)) { setStatus(`site name '${name}': letters, digits and _, not starting with a digit`, "error"); return; }
    if (st.sites.some(s => s.name === name)) { setStatus(`site name '${name}' is taken`, "error"); return; }
    const s = { name, was: null, position_m: [r3(x), r3(y)], priority: 1, comment: "", in_plan: false, zone: null };
    st.sites.push(s); $("new-name").value = ""; st.selected = s;
    changed(`added ${name} at (${s.position_m[0].toFixed(3)}, ${s.position_m[1].toFixed(3)}) m`);
    redraw(); refreshZones([s]);
  });
  svg.addEventListener("mousemove", (evt) => {
    const [x, y] = eventWorld(evt);
    $("cursor").textContent = `x ${x.toFixed(3)} m, y ${y.toFixed(3)} m`;
  });
  window.addEventListener("mousemove", (evt) => {
    if (!st.drag) return;
    const [x, y] = eventWorld(evt), s = st.drag;
    s.position_m = [r3(x), r3(y)]; st.moved = true;
    const [px, py] = toMap(x, y), g = $("site-" + s.name);
    if (g) { g.querySelector("circle").setAttribute("cx", px); g.querySelector("circle").setAttribute("cy", py);
             g.querySelector("text").setAttribute("x", px + Number(g.querySelector("circle").getAttribute("r")) + 3 * st.u);
             g.querySelector("text").setAttribute("y", py + 4.5 * st.u); }
  });
  window.addEventListener("mouseup", () => {
    const s = st.drag; st.drag = null;
    if (s && st.moved) { changed(`moved ${s.name} to (${s.position_m[0].toFixed(3)}, ${s.position_m[1].toFixed(3)}) m`); redraw(); refreshZones([s]); }
    setTimeout(() => { st.moved = false; }, 0);
  });
  $("add-site").addEventListener("click", () => {
    st.adding = !st.adding;
    $("add-site").classList.toggle("on", st.adding); svg.classList.toggle("adding", st.adding);
    setStatus(st.adding ? "click on the map to add a site" : (st.dirty ? "unsaved changes" : "ready"), st.adding || st.dirty ? "busy" : "ok");
  });
  $("show-rog").addEventListener("change", () => $("terrain").setAttribute("href", terrainUrl()));
  $("show-texture").addEventListener("change", () => $("terrain").setAttribute("href", terrainUrl()));
  $("plan").addEventListener("click", doPlan);
  $("save").addEventListener("click", doSave);
  window.addEventListener("resize", () => { layout(); drawWorld(); drawSites(); redrawPlan(); });
  window.addEventListener("beforeunload", (e) => { if (st.dirty) { e.preventDefault(); e.returnValue = ""; } });
}

function redrawPlan() {
  const g = $("layer-paths"); g.textContent = "";
  if (!st.plan) return;
  for (const leg of st.plan.legs) {
    if (leg.polyline.length < 2) continue;
    el("polyline", { class: "leg", "data-to": leg.to, points: leg.polyline.map(q => toMap(q[0], q[1]).join(",")).join(" ") }, g);
  }
}
async function doPlan() {
  setStatus("planning…", "busy"); $("plan").disabled = true;
  try {
    const p = await api("POST", "/api/plan", { sites: st.sites.map(siteOut) });
    st.plan = p;
    redrawPlan();
    for (const s of st.sites) if (p.zones[s.name]) s.zone = p.zones[s.name];
    drawList(); showTether();
    const rows = p.legs.map((l, k) => `<tr><td>${k + 1}</td><td>${esc(l.from)}</td><td>${esc(l.to)}</td><td class="num">${l.tether_m.toFixed(2)}</td><td class="num">${l.used_m.toFixed(2)}</td><td class="num">${l.left_m.toFixed(2)}</td></tr>`).join("");
    const why = Object.entries(p.reasons).map(([n, r]) => `<li>${esc(n)}: ${esc(r)}</li>`).join("");
    $("plan-result").innerHTML = `<b>Planned ring</b> (${p.order.length} sites, ${p.plan_ms.toFixed(0)} ms; ${esc(p.note)})
      <table><thead><tr><th>leg</th><th>from</th><th>to</th><th>tether m</th><th>used m</th><th>left m</th></tr></thead><tbody>${rows}</tbody></table>
      ${p.skipped.length ? "<p>skipped (optional): " + p.skipped.map(esc).join(", ") + "</p>" : ""}
      ${p.unreachable.length ? "<p><b>unreachable: " + p.unreachable.map(esc).join(", ") + "</b></p>" : ""}
      ${why ? "<ul>" + why + "</ul>" : ""}`;
    setStatus(`planned ${p.order.length} of ${st.sites.length} sites: tether ${p.used_m.toFixed(2)} of ${p.budget_m.toFixed(2)} m` +
              (st.dirty ? " (unsaved changes)" : ""), p.ok ? "ok" : "error");
  } catch (e) { setStatus("plan: " + e.message, "error"); }
  finally { $("plan").disabled = !st.m.plan_enabled; }
}
async function doSave() {
  setStatus("saving…", "busy"); $("save").disabled = true;
  try {
    const r = await api("POST", "/api/save", { sites: st.sites.map(siteOut), version: st.m.version });
    const keepPlan = st.plan;
    load(r.mission); st.dirty = false; st.plan = keepPlan; showTether();
    setStatus(r.message, "ok");
  } catch (e) { setStatus(e.message, "error"); }
  finally { $("save").disabled = false; }
}
function load(m) {
  st.m = m;
  const sel = st.selected ? st.selected.name : null;
  st.sites = m.sites.map(s => Object.assign({ zone: null }, s));
  st.selected = st.sites.find(s => s.name === sel) || null;
  $("title").textContent = "Mission Interface: " + m.name;
  $("file").textContent = m.file;
  $("description").textContent = m.description;
  $("plan").disabled = !m.plan_enabled;
  if (!m.plan_enabled) $("plan").title = "planning is off (--no-plan)";
  layout(); drawWorld(); redraw(); showTether(); refreshZones(st.sites);
}
async function init() {
  try {
    const m = await api("GET", "/api/mission");
    mapEvents(); load(m);
    const img = $("terrain");
    img.addEventListener("load", () => { document.body.dataset.ready = "1"; if (!st.dirty) setStatus("ready", "ok"); }, { once: true });
    img.addEventListener("error", () => setStatus("terrain image failed to load", "error"), { once: true });
    img.setAttribute("href", terrainUrl());
  } catch (e) { setStatus("cannot load the mission: " + e.message, "error"); }
}
init();
</script>
</body>
</html>
"""  # noqa: E501 - served byte for byte; wrapping would change the page
