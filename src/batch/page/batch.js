// The batch status page: polls /api/status every two seconds and redraws the table; a done
// task's first picture is shown (its URL carries the task's start time, so a re-run reloads it).
"use strict";

const rows = new Map();

function cell(tr, text, cls) {
  const td = document.createElement("td");
  if (cls) td.className = cls;
  td.textContent = text;
  tr.appendChild(td);
  return td;
}

function badge(state) {
  const b = document.createElement("span");
  b.className = "badge";
  b.dataset.state = state;
  b.textContent = state;
  return b;
}

function seconds(t) {
  if (t.seconds !== undefined) return t.seconds.toFixed(2) + " s";
  if (t.running_for !== undefined) return "for " + Math.round(t.running_for) + " s";
  return "";
}

function row(t) {
  const tr = document.createElement("tr");
  cell(tr, String(t.index));
  cell(tr, t.task);
  cell(tr, "").appendChild(badge(t.state));
  cell(tr, seconds(t));
  cell(tr, t.host || "");
  const pic = cell(tr, "");
  if (t.state === "done" && t.pictures > 0) {
    const img = document.createElement("img");
    img.alt = t.task;
    img.loading = "lazy";
    img.src = "/picture/" + t.index + "/0?v=" + encodeURIComponent(String(t.started));
    pic.appendChild(img);
  } else if (t.why) {
    pic.className = "why";
    pic.textContent = t.why;
  }
  return tr;
}

function render(status) {
  document.getElementById("jobs").textContent = status.jobs;
  const counts = document.getElementById("counts");
  counts.replaceChildren();
  for (const [state, n] of Object.entries(status.counts)) {
    const b = badge(state);
    b.textContent = n + " " + state;
    counts.appendChild(b);
  }
  const body = document.getElementById("tasks");
  for (const t of status.tasks) {
    const key = JSON.stringify(t);
    const old = rows.get(t.index);
    if (old && old.key === key) continue;
    const tr = row(t);
    if (old) body.replaceChild(tr, old.tr); else body.appendChild(tr);
    rows.set(t.index, { key, tr });
  }
}

async function poll() {
  try {
    const response = await fetch("/api/status", { cache: "no-store" });
    if (!response.ok) throw new Error(response.statusText);
    render(await response.json());
    document.getElementById("connection").hidden = true;
  } catch (e) {
    document.getElementById("connection").hidden = false;
  }
  setTimeout(poll, 2000);
}

poll();
