// Plots of a page: every element with data-figures="<url>" gets the Plotly figures that URL
// returns (server-built JSON, already downsampled). A figure is drawn when it comes near the
// viewport, so a page with many plots opens at once; re-run after htmx swaps a part in.
"use strict";

const CONFIG = {
  responsive: true,
  displaylogo: false,
  toImageButtonOptions: { format: "png", scale: 2 },
  modeBarButtonsToRemove: ["select2d", "lasso2d"],
};
const pending = new Map(); // placeholder element -> figure
async function draw(el) {
  const fig = pending.get(el);
  if (!fig) return;
  pending.delete(el);
  observer.unobserve(el);
  await Plotly.newPlot(el, fig.data, fig.layout, CONFIG);
  el.dataset.traces = String(fig.data.length);
  el.dispatchEvent(new CustomEvent("plot-drawn", { bubbles: true }));
}

const observer = new IntersectionObserver(
  (entries) => entries.filter((e) => e.isIntersecting).forEach((e) => draw(e.target)),
  { rootMargin: "400px 0px" },
);

function note(container, text) {
  container.innerHTML = "";
  const p = document.createElement("p");
  p.className = "muted";
  p.textContent = text;
  container.append(p);
}

export async function loadFigures(container) {
  container.setAttribute("aria-busy", "true");
  let figures;
  try {
    const r = await fetch(container.dataset.figures, { credentials: "same-origin" });
    figures = await r.json();
    if (!r.ok || !Array.isArray(figures)) {
      note(container, figures.message || `no plots (${r.status})`);
      container.dataset.rendered = "0";
      return;
    }
  } finally {
    container.removeAttribute("aria-busy");
  }
  container.innerHTML = "";
  for (const fig of figures) {
    const el = document.createElement("div");
    el.className = "plot";
    el.style.height = `${fig.layout.height || 320}px`;
    el.setAttribute("role", "img");
    el.setAttribute("aria-label", fig.layout.title.text);
    container.append(el);
    pending.set(el, fig);
    observer.observe(el);
  }
  container.dataset.rendered = String(figures.length);
  container.dispatchEvent(new CustomEvent("figures-loaded", { bubbles: true }));
}

// draws every figure still waiting (printing, exporting, a test that checks every plot)
window.startlabDrawAll = () => Promise.all([...pending.keys()].map(draw));

function loadAll() {
  for (const el of document.querySelectorAll("[data-figures]:not([data-loading])")) {
    el.dataset.loading = "1";
    loadFigures(el);
  }
}

window.addEventListener("DOMContentLoaded", loadAll);
document.body.addEventListener("htmx:afterSettle", loadAll);
