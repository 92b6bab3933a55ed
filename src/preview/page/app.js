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
// The per-run token every state-changing request carries (the server embeds it in the page).
const TOKEN = document.querySelector('meta[name="regionink-token"]')?.content ?? "";
// The last refusal of each control, by "node.param".
const controlErrors = new Map();
// The large picture's zoom and pan: scale 0 means "fit".
let view = { scale: 0, x: 0, y: 0 };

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

function renderDetail(force = false) {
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
        const vp = el("div", { class: "viewport" });
        const img = el("img", { src: urlAt(im), alt: `${n.name}.${im.port}` });
        img.addEventListener("load", applyView);
        vp.append(img);
        wireViewport(vp);
        f.append(vp, el("figcaption", {}, `${im.port} · ${im.width}×${im.height}`));
        return f;
      }),
    );
  }
  renderControls(n, force);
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

// A state-changing request: a same-origin POST with the token; the server's {ok, error}.
async function post(path, body) {
  try {
    const r = await fetch(path, {
      method: "POST",
      headers: { "Content-Type": "application/json", "X-Regionink-Token": TOKEN },
      body: JSON.stringify(body),
    });
    const type = r.headers.get("Content-Type") ?? "";
    if (type.startsWith("application/json")) return await r.json();
    return { ok: false, error: await r.text() };
  } catch (e) {
    return { ok: false, error: String(e) };
  }
}

async function setParam(node, param, value) {
  const key = `${node}.${param}`;
  const r = await post("/api/set", { node, param, value });
  if (r.ok) controlErrors.delete(key);
  else controlErrors.set(key, r.error);
  const err = document.querySelector(`#detail-controls tr[data-param="${CSS.escape(param)}"] .error`);
  if (err && openNode === node) err.textContent = r.ok ? "" : r.error;
  return r;
}

async function save(force) {
  const r = await post("/api/save", { force });
  showTuneError(r.ok ? null : r.error);
}

async function revert() {
  controlErrors.clear();
  const r = await post("/api/revert", {});
  showTuneError(r.ok ? null : r.error);
  renderDetail(true);
}

function showTuneError(text) {
  $("tune-error").hidden = !text;
  $("tune-error-text").textContent = text ?? "";
  // The node's view is modal: it shows the error too.
  $("detail-tune-error").hidden = !text;
  $("detail-tune-error").textContent = text ?? "";
}

function renderTuning(state) {
  const n = state.overrides.length;
  $("tuning").hidden = n === 0;
  const count = n === 1 ? "1 change pending" : `${n} changes pending`;
  $("pending-count").textContent = count;
  $("detail-tuning").hidden = n === 0;
  $("detail-tuning").querySelector(".pending-count").textContent = count;
  $("file-changed").hidden = !state.file_changed_while_pending;
}

const NUMBER = /^(Option<)?(f32|f64|u8|u16|u32|u64|usize|i8|i16|i32|i64|isize)>?$/;
const INTEGER = /^(Option<)?(u8|u16|u32|u64|usize|i8|i16|i32|i64|isize)>?$/;

// A number as RON text for the parameter's type (floats keep a decimal point).
function numberText(c, v) {
  if (INTEGER.test(c.ty)) return String(Math.round(v));
  return Number.isInteger(v) ? v.toFixed(1) : String(v);
}

// The variants of an enum parameter, when its doc or values name them (`A | B`, `A`, `B`).
function variants(c, text) {
  const ident = /^[A-Z][A-Za-z0-9]*$/;
  if (!ident.test(text)) return [];
  const found = new Set();
  for (const m of c.doc.matchAll(/`([A-Z][A-Za-z0-9]*)`/g)) found.add(m[1]);
  for (const m of c.doc.matchAll(/\b([A-Z][A-Za-z0-9]*)\s*\|\s*(?=[A-Z])/g)) found.add(m[1]);
  for (const m of c.doc.matchAll(/\|\s*([A-Z][A-Za-z0-9]*)\b/g)) found.add(m[1]);
  for (const v of [text, c.default, c.value]) if (v && ident.test(v)) found.add(v);
  return found.size >= 2 ? [...found] : [];
}

// The entries of a RON list `[a, b(c, d), e]` at its top level, or null when it is not one.
function listEntries(text) {
  const t = text.trim();
  if (!t.startsWith("[") || !t.endsWith("]")) return null;
  const out = [];
  let depth = 0, start = 1, quote = false;
  for (let i = 1; i < t.length - 1; i++) {
    const ch = t[i];
    if (quote) { if (ch === "\\") i++; else if (ch === '"') quote = false; continue; }
    if (ch === '"') quote = true;
    else if ("([{".includes(ch)) depth++;
    else if (")]}".includes(ch)) depth--;
    else if (ch === "," && depth === 0) { out.push(t.slice(start, i).trim()); start = i + 1; }
  }
  const last = t.slice(start, t.length - 1).trim();
  if (last) out.push(last);
  return out;
}

// One parameter's control: what the page may set, by its type and value.
function control(node, c) {
  const text = c.pending ?? c.value ?? c.default ?? "";
  const commit = (value) => setParam(node, c.name, value);
  const wrap = el("span", { class: "control" });
  if (c.locked) {
    const input = el("input", { type: "text", disabled: "", value: text, title: c.locked });
    wrap.append(input, el("span", { class: "doc" }, ` (${c.locked})`));
    return wrap;
  }
  const num = Number(text);
  if (NUMBER.test(c.ty) && text.trim() !== "" && Number.isFinite(num)) {
    const field = el("input", { type: "number", value: text, "data-role": "number" });
    if (INTEGER.test(c.ty)) field.step = "1"; else field.step = "any";
    if (c.range) {
      const [lo, hi] = c.range;
      const slider = el("input", { type: "range", min: lo, max: hi, value: num, "data-role": "slider" });
      slider.step = INTEGER.test(c.ty) ? "1" : String((hi - lo) / 1000);
      let timer = null;
      slider.addEventListener("input", () => {
        field.value = numberText(c, Number(slider.value));
        clearTimeout(timer);
        timer = setTimeout(() => commit(field.value), 120);
      });
      slider.addEventListener("change", () => { clearTimeout(timer); commit(numberText(c, Number(slider.value))); });
      field.addEventListener("change", () => { slider.value = field.value; commit(numberText(c, Number(field.value))); });
      wrap.append(slider, " ", field);
    } else {
      field.addEventListener("change", () => commit(numberText(c, Number(field.value))));
      wrap.append(field);
    }
    return wrap;
  }
  if (c.ty === "bool" && (text === "true" || text === "false")) {
    const box = el("input", { type: "checkbox", "data-role": "checkbox" });
    box.checked = text === "true";
    box.addEventListener("change", () => commit(box.checked ? "true" : "false"));
    wrap.append(box);
    return wrap;
  }
  const rgb = /^([(\[])\s*(\d{1,3})\s*,\s*(\d{1,3})\s*,\s*(\d{1,3})\s*[)\]]$/.exec(text.trim());
  if (rgb && /u8; 3|u8, u8, u8|Rgb/.test(c.ty) && rgb.slice(2).every((v) => Number(v) <= 255)) {
    // A colour (r, g, b), 0-255: a colour picker, written back in the same brackets.
    const hex = (v) => Number(v).toString(16).padStart(2, "0");
    const picker = el("input", { type: "color", value: `#${rgb.slice(2).map(hex).join("")}`, "data-role": "colour" });
    const [open, close] = rgb[1] === "[" ? ["[", "]"] : ["(", ")"];
    picker.addEventListener("change", () => {
      const v = picker.value;
      const parts = [1, 3, 5].map((k) => parseInt(v.slice(k, k + 2), 16));
      commit(`${open}${parts.join(", ")}${close}`);
    });
    wrap.append(picker);
    return wrap;
  }
  const options = variants(c, text);
  if (options.length > 0) {
    const select = el("select", { "data-role": "select" });
    for (const v of options) select.append(el("option", { value: v }, v));
    select.value = text;
    select.addEventListener("change", () => commit(select.value));
    wrap.append(select);
    return wrap;
  }
  const entries = c.ty.startsWith("Vec<") ? listEntries(text) : null;
  if (entries !== null) {
    // A list (the stroke modifier stack): one field per entry, added, removed and moved.
    const list = el("ol", { "data-role": "list" });
    const send = () => commit(`[${[...list.querySelectorAll("input")].map((i) => i.value.trim()).filter((v) => v).join(", ")}]`);
    const row = (value) => {
      const li = el("li");
      const input = el("input", { type: "text", value });
      input.addEventListener("change", send);
      const up = el("button", { type: "button", title: "move up" }, "↑");
      up.addEventListener("click", () => { if (li.previousSibling) { list.insertBefore(li, li.previousSibling); send(); } });
      const down = el("button", { type: "button", title: "move down" }, "↓");
      down.addEventListener("click", () => { if (li.nextSibling) { list.insertBefore(li.nextSibling, li); send(); } });
      const remove = el("button", { type: "button", title: "remove" }, "×");
      remove.addEventListener("click", () => { li.remove(); send(); });
      li.append(input, " ", up, down, remove);
      return li;
    };
    list.append(...entries.map(row));
    const add = el("button", { type: "button" }, "add");
    add.addEventListener("click", () => { const li = row(""); list.append(li); li.querySelector("input").focus(); });
    wrap.append(list, add);
    return wrap;
  }
  const field = el("input", { type: "text", value: text, "data-role": "text", placeholder: c.default ?? "" });
  field.addEventListener("change", () => commit(field.value));
  wrap.append(field);
  return wrap;
}

// The Tune table: rebuilt when the node or its controls change, never under the user's hand.
function renderControls(n, force) {
  const body = $("detail-controls").tBodies[0];
  const signature = JSON.stringify([n.name, n.controls.map((c) => [c.name, c.value, c.pending, c.locked])]);
  if (!force && body.dataset.signature === signature) return;
  if (!force && body.contains(document.activeElement) && body.dataset.node === n.name) return;
  body.dataset.signature = signature;
  body.dataset.node = n.name;
  const rows = n.controls.map((c) => {
    const tr = el("tr", { "data-param": c.name });
    if (c.pending !== null) tr.classList.add("pending");
    if (c.locked) tr.classList.add("locked");
    const th = el("th", {}, c.name);
    th.title = `${c.ty}${c.range ? ` in [${c.range[0]}, ${c.range[1]}]` : ""}${c.default ? `; default ${c.default}` : ""}`;
    const td = el("td");
    td.append(control(n.name, c), el("span", { class: "error" }, controlErrors.get(`${n.name}.${c.name}`) ?? ""));
    if (c.doc) td.append(el("div", { class: "doc" }, c.doc));
    tr.append(th, td);
    return tr;
  });
  if (rows.length === 0) rows.push(el("tr", {}, "(no parameters)"));
  body.replaceChildren(...rows);
}

// The large picture's zoom (wheel, around the cursor), pan (drag), fit and 1:1. `view.scale`
// is screen pixels per picture pixel (1: 1:1); 0 means "fit".
function applyView() {
  for (const vp of document.querySelectorAll("#detail-images .viewport")) {
    const img = vp.querySelector("img");
    if (view.scale === 0) {
      for (const k of ["transform", "width", "height", "maxWidth", "maxHeight"]) img.style[k] = "";
      vp.style.height = "";
      vp.classList.remove("zoomed");
      continue;
    }
    vp.style.height = "70vh";
    Object.assign(img.style, {
      width: `${img.naturalWidth}px`, height: `${img.naturalHeight}px`, maxWidth: "none", maxHeight: "none",
      transform: `translate(${view.x}px, ${view.y}px) scale(${view.scale})`,
    });
    vp.classList.toggle("zoomed", view.scale > 1);
  }
}

// The scale "fit" shows the picture at (object-fit: contain).
function fittedScale(img) {
  const r = img.getBoundingClientRect();
  if (!img.naturalWidth || !img.naturalHeight) return 1;
  return Math.min(r.width / img.naturalWidth, r.height / img.naturalHeight);
}

function wireViewport(vp) {
  const img = vp.querySelector("img");
  vp.addEventListener("wheel", (e) => {
    e.preventDefault();
    const r = vp.getBoundingClientRect();
    const px = e.clientX - r.left, py = e.clientY - r.top;
    const old = view.scale === 0 ? fittedScale(img) : view.scale;
    const next = Math.min(64, Math.max(0.05, old * (e.deltaY < 0 ? 1.25 : 0.8)));
    if (view.scale === 0) view = { scale: old, x: 0, y: 0 };
    // The point under the cursor stays under it.
    view.x = px - ((px - view.x) * next) / old;
    view.y = py - ((py - view.y) * next) / old;
    view.scale = next;
    applyView();
  }, { passive: false });
  vp.addEventListener("pointerdown", (e) => {
    if (view.scale === 0) view = { scale: fittedScale(img), x: 0, y: 0 };
    const start = { x: e.clientX - view.x, y: e.clientY - view.y };
    vp.setPointerCapture(e.pointerId);
    const move = (m) => { view.x = m.clientX - start.x; view.y = m.clientY - start.y; applyView(); };
    const up = () => { vp.removeEventListener("pointermove", move); vp.removeEventListener("pointerup", up); };
    vp.addEventListener("pointermove", move);
    vp.addEventListener("pointerup", up);
  });
}

// Compare: two pictures of the same size, one over the other, split where the pointer drags.
let compareSplit = 50;
function renderCompare(state) {
  const pictures = [];
  for (const n of state.nodes) for (const im of n.images) pictures.push({ key: `${n.name}.${im.port}`, im });
  const fill = (select) => {
    const was = select.value;
    const have = [...select.options].map((o) => o.value + o.textContent).join("|");
    const want = pictures.map((p) => p.key + `${p.key} (${p.im.width}×${p.im.height})`).join("|");
    if (have !== want) {
      select.replaceChildren(...pictures.map((p) => el("option", { value: p.key }, `${p.key} (${p.im.width}×${p.im.height})`)));
      if (pictures.some((p) => p.key === was)) select.value = was;
    }
  };
  const a = $("compare-a"), b = $("compare-b");
  fill(a);
  fill(b);
  const pa = pictures.find((p) => p.key === a.value);
  for (const o of b.options) {
    const p = pictures.find((q) => q.key === o.value);
    o.disabled = !!pa && !!p && (p.im.width !== pa.im.width || p.im.height !== pa.im.height);
  }
  if (b.selectedOptions[0]?.disabled || b.value === a.value) {
    const other = [...b.options].find((o) => !o.disabled && o.value !== a.value);
    if (other) b.value = other.value;
  }
  const pb = pictures.find((p) => p.key === b.value);
  const setSrc = (img, p) => { if (p && img.getAttribute("src") !== urlAt(p.im)) img.setAttribute("src", urlAt(p.im)); };
  setSrc($("compare-img-a"), pa);
  setSrc($("compare-img-b"), pb);
  $("compare-img-b").style.clipPath = `inset(0 0 0 ${compareSplit}%)`;
  $("compare-split").style.left = `${compareSplit}%`;
}

function render(state) {
  current = state;
  renderHeader(state);
  renderTuning(state);
  renderError(state);
  renderDag(state);
  renderScrubber(state);
  renderGrid(state);
  renderCompare(state);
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

$("detail").addEventListener("close", () => { openNode = null; view = { scale: 0, x: 0, y: 0 }; });
$("save").addEventListener("click", () => save(false));
$("revert").addEventListener("click", revert);
$("detail-save").addEventListener("click", () => save(false));
$("detail-revert").addEventListener("click", revert);
$("save-anyway").addEventListener("click", () => save(true));
$("revert-all").addEventListener("click", revert);
$("zoom-fit").addEventListener("click", () => { view = { scale: 0, x: 0, y: 0 }; applyView(); });
$("zoom-1").addEventListener("click", () => { view = { scale: 1, x: 0, y: 0 }; applyView(); });
for (const id of ["compare-a", "compare-b"]) $(id).addEventListener("change", () => current && renderCompare(current));
$("compare-view").addEventListener("pointerdown", (e) => {
  const box = $("compare-view");
  const at = (m) => {
    const r = box.getBoundingClientRect();
    compareSplit = Math.min(100, Math.max(0, ((m.clientX - r.left) / r.width) * 100));
    if (current) renderCompare(current);
  };
  at(e);
  box.setPointerCapture(e.pointerId);
  box.addEventListener("pointermove", at);
  box.addEventListener("pointerup", () => box.removeEventListener("pointermove", at), { once: true });
});
$("frame").addEventListener("input", (e) => {
  shownFrame = Number(e.target.value);
  if (current) render(current);
});
connect();
