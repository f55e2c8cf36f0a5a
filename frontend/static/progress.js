// A job's live progress from its server-sent event stream: the bar, the mesh, iteration and
// objective; on the terminal status the page reloads to show the result or the reason.
"use strict";

const box = document.getElementById("job");
const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);

function show(p) {
  const pct = Math.max(0, Math.min(100, Number(p.percent || 0)));
  const bar = box.querySelector(".progress");
  bar.querySelector(".fill").style.width = `${pct}%`;
  bar.setAttribute("aria-valuenow", pct.toFixed(1));
  const text = document.getElementById("progress-text");
  if (p.iteration !== undefined) {
    const obj = Number(p.objective);
    text.textContent = `mesh ${(p.mesh_step || 0) + 1} (${p.n_intervals} intervals), iteration ${p.iteration}, objective ${obj.toPrecision(5)}`;
  } else if (p.stage === "preliminary") {
    text.textContent = `first answer: objective ${Number(p.objective).toPrecision(5)}; refining`;
    const link = document.getElementById("preliminary");
    if (link) link.hidden = false;
  } else if (p.stage) {
    text.textContent = p.stage === "building" ? `building mesh ${(p.mesh_step || 0) + 1} (${p.n_intervals} intervals)` : p.stage;
  }
}

if (!TERMINAL.has(box.dataset.status)) {
  const source = new EventSource(box.dataset.events);
  source.addEventListener("progress", (e) => show(JSON.parse(e.data).data));
  source.addEventListener("status", (e) => {
    const s = JSON.parse(e.data).data.status;
    const el = document.getElementById("status");
    el.textContent = s;
    el.className = `status ${s}`;
    if (TERMINAL.has(s)) {
      source.close();
      if (s === "succeeded") show({ percent: 100, stage: "done" });
      window.location.reload();
    }
  });
}
