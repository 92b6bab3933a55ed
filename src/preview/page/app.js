// regionink preview: renders the state the server streams on /events. Nothing here reloads the
// page: every event updates the parts that changed (a picture is fetched again only when its
// address, which carries its content key, changed).
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";
const NODE_W = 150;
const NODE_H = 34;
const GAP_X = 12;
const GAP_Y = 26;

let current = null;
let openNode = null;
// The frame the scrubber shows; null: the range's first frame (the pictures of the run).
let shownFrame = null;

const $ = (id) => document.getElementById(id);

function el(tag, attrs = {}, text) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

function svg(tag, attrs = {}) {
  const e = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  return e;
}

function seconds(s) {
  if (s === null || s === undefined) return "";
  return s < 1 ? `${(s * 1000).toFixed(s < 0.01 ? 1 : 0)} ms` : `${s.toFixed(2)} s`;
}

function timing(node) {
  const parts = [];
  if (node.state === "computed") parts.push(`computed in ${seconds(node.seconds)}`);
  else if (node.state === "cached") {
    parts.push(`loaded from the cache in ${seconds(node.seconds)}`);
    if (node.computed_seconds !== null) parts.push(`computed in ${seconds(node.computed_seconds)}`);
  } else if (node.computed_seconds !== null) parts.push(`last computed in ${seconds(node.computed_seconds)}`);
  return parts.join("; ");
}

function renderHeader(state) {
  $("graph-file").textContent = state.graph;
  const phase = $("phase");
  phase.dataset.phase = state.phase;
  phase.textContent = { invalid: "graph invalid", refused: "cannot run" }[state.phase] ?? state.phase;
  $("run-info").textContent =
    state.run > 0 ? `run ${state.run}${state.phase === "running" ? "" : `, ${seconds(state.seconds)}`}` : "";
  document.body.dataset.version = state.version;
  document.body.dataset.run = state.run;
  document.body.dataset.phase = state.phase;
}

function renderError(state) {
  const box = $("error");
  const failed = state.nodes.filter((n) => n.state === "failed");
  if (state.error) {
    $("error-title").textContent = state.phase === "invalid" ? "The graph has errors" : "The run could not start";
    $("error-text").textContent = state.error;
    box.hidden = false;
  } else if (failed.length > 0) {
    $("error-title").textContent = failed.length === 1 ? "A node failed" : `${failed.length} nodes failed`;
    $("error-text").textContent = failed.map((n) => `${n.name} (${n.stage}): ${n.error}`).join("\n");
    box.hidden = false;
  } else {
    box.hidden = true;
  }
}

// Layers top to bottom by longest path from a source (nodes arrive in topological order); a
// layer's nodes side by side, centred.
function layout(nodes) {
  const depth = new Map();
  for (const n of nodes) {
    let d = 0;
    for (const inp of n.inputs) d = Math.max(d, (depth.get(inp.source) ?? 0) + 1);
    depth.set(n.name, d);
  }
  const layers = [];
  for (const n of nodes) (layers[depth.get(n.name)] ??= []).push(n.name);
  const widest = Math.max(1, ...layers.map((l) => l.length));
  const width = 16 + widest * NODE_W + (widest - 1) * GAP_X;
  const pos = new Map();
  layers.forEach((layer, d) => {
    const span = layer.length * NODE_W + (layer.length - 1) * GAP_X;
    layer.forEach((name, k) => {
      pos.set(name, { x: (width - span) / 2 + k * (NODE_W + GAP_X), y: 8 + d * (NODE_H + GAP_Y) });
    });
  });
  return { pos, width, height: 16 + layers.length * (NODE_H + GAP_Y) - GAP_Y };
}

function renderDag(state) {
  const dag = $("dag");
  dag.replaceChildren();
  const { pos, width, height } = layout(state.nodes);
  dag.setAttribute("viewBox", `0 0 ${width} ${height}`);
  dag.setAttribute("width", width);
  dag.setAttribute("height", height);
  for (const n of state.nodes) {
    const to = pos.get(n.name);
    for (const inp of n.inputs) {
      const from = pos.get(inp.source);
      if (!from) continue;
      const x0 = from.x + NODE_W / 2, y0 = from.y + NODE_H, x1 = to.x + NODE_W / 2, y1 = to.y;
      const mid = (y0 + y1) / 2;
      const path = svg("path", { d: `M${x0},${y0} C${x0},${mid} ${x1},${mid} ${x1},${y1}`, class: "edge" });
      const title = svg("title");
      title.textContent = `${inp.source}.${inp.source_port} → ${n.name}.${inp.port}`;
      path.appendChild(title);
      dag.appendChild(path);
    }
  }
  for (const n of state.nodes) {
    const p = pos.get(n.name);
    const g = svg("g", { class: "node", "data-node": n.name, "data-state": n.state, tabindex: "0" });
    g.appendChild(svg("rect", { x: p.x, y: p.y, width: NODE_W, height: NODE_H, rx: 6 }));
    const name = svg("text", { x: p.x + 8, y: p.y + 14, class: "name" });
    name.textContent = n.name.length > 20 ? n.name.slice(0, 19) + "…" : n.name;
    const stage = svg("text", { x: p.x + 8, y: p.y + 28, class: "stage" });
    stage.textContent = `${n.stage} · ${n.state}`;
    const title = svg("title");
    title.textContent = `${n.name} (${n.stage}): ${n.state}${n.error ? "\n" + n.error : ""}`;
    g.append(name, stage, title);
    g.addEventListener("click", () => openDetail(n.name));
    g.addEventListener("keydown", (e) => { if (e.key === "Enter") openDetail(n.name); });
    dag.appendChild(g);
  }
}

// Where a picture is fetched at the frame the scrubber shows.
function urlAt(im) {
  if (shownFrame === null) return im.url;
  return im.frames.find((f) => f.frame === shownFrame)?.url ?? im.url;
}

function renderScrubber(state) {
  const box = $("scrubber");
  const frames = [...state.frames].sort((a, b) => a - b);
  box.hidden = frames.length < 2;
  if (box.hidden) {
    shownFrame = null;
    return;
  }
  const input = $("frame");
  input.min = frames[0];
  input.max = frames[frames.length - 1];
  if (shownFrame !== null && !frames.includes(shownFrame)) shownFrame = null;
  input.value = shownFrame ?? frames[0];
  $("frame-value").textContent = `frame ${input.value} (${frames.length} drawn)`;
}

function renderGrid(state) {
  const grid = $("grid");
  const wanted = [];
  for (const n of state.nodes) for (const im of n.images) wanted.push([n, im]);
  $("no-images").hidden = wanted.length > 0;
  const keep = new Set(wanted.map(([n, im]) => `${n.name}\u0000${im.port}`));
  for (const card of [...grid.children]) if (!keep.has(card.dataset.key)) card.remove();
  let before = grid.firstChild;
  for (const [n, im] of wanted) {
    const key = `${n.name}\u0000${im.port}`;
    let card = [...grid.children].find((c) => c.dataset.key === key);
    if (!card) {
      card = el("figure", { class: "thumb", "data-node": n.name, "data-port": im.port });
      card.dataset.key = key;
      const img = el("img", { alt: `${n.name}.${im.port}` });
      const cap = el("figcaption");
      card.append(img, cap);
      card.addEventListener("click", () => openDetail(card.dataset.node));
    }
    if (card !== before) grid.insertBefore(card, before);
    before = card.nextSibling;
    card.dataset.state = n.state;
    const img = card.querySelector("img");
    const url = urlAt(im);
    if (img.getAttribute("src") !== url) img.setAttribute("src", url);
    const label = n.images.length > 1 ? `${n.name}.${im.port}` : n.name;
    card.querySelector("figcaption").textContent = `${label} · ${im.width}×${im.height} · ${n.state}`;
  }
}

function openDetail(name) {
  openNode = name;
  renderDetail();
  const dialog = $("detail");
  if (!dialog.open) dialog.showModal();
}

function renderDetail() {
  if (!current || openNode === null) return;
  const n = current.nodes.find((x) => x.name === openNode);
  const dialog = $("detail");
  if (!n) {
    if (dialog.open) dialog.close();
    return;
  }
  dialog.dataset.node = n.name;
  $("detail-name").textContent = n.name;
  $("detail-stage").textContent = n.stage;
  const badge = $("detail-state");
  badge.textContent = n.state;
  badge.dataset.state = n.state;
  $("detail-timing").textContent = timing(n);
  const err = $("detail-error");
  err.hidden = !n.error;
  err.textContent = n.error ?? "";
  $("detail-warnings").replaceChildren(...n.warnings.map((w) => el("li", { class: "warning" }, w)));
  const images = $("detail-images");
  const have = [...images.querySelectorAll("img")].map((i) => i.getAttribute("src"));
  const want = n.images.map(urlAt);
  if (have.join("\n") !== want.join("\n")) {
    images.replaceChildren(
      ...n.images.map((im) => {
        const f = el("figure");
        f.append(el("img", { src: urlAt(im), alt: `${n.name}.${im.port}` }), el("figcaption", {}, `${im.port} · ${im.width}×${im.height}`));
        return f;
      }),
    );
  }
  const rows = Object.entries(n.params).map(([k, v]) => {
    const tr = el("tr");
    tr.append(el("th", {}, k), el("td", {}, v));
    return tr;
  });
  if (rows.length === 0) rows.push(el("tr", {}, "(defaults only)"));
  $("detail-params").tBodies[0].replaceChildren(...rows);
  $("detail-inputs").replaceChildren(
    ...(n.inputs.length
      ? n.inputs.map((i) => el("li", {}, `${i.port} ← ${i.source}.${i.source_port}`))
      : [el("li", { class: "muted" }, "none")]),
  );
}

function render(state) {
  current = state;
  renderHeader(state);
  renderError(state);
  renderDag(state);
  renderScrubber(state);
  renderGrid(state);
  renderDetail();
}

function connect() {
  const events = new EventSource("/events");
  events.addEventListener("state", (e) => {
    $("connection").hidden = true;
    render(JSON.parse(e.data));
  });
  events.addEventListener("error", () => { $("connection").hidden = false; });
}

$("detail").addEventListener("close", () => { openNode = null; });
$("frame").addEventListener("input", (e) => {
  shownFrame = Number(e.target.value);
  if (current) render(current);
});
connect();
