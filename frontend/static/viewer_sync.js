// The adapter between viser's playback client (same-origin iframe) and the result page's
// plots: a cursor on every plot follows the viewer's time (on a plot vs crank angle, at the
// angle its twin plot vs time reaches then), and clicking a plot vs time seeks the viewer.
// viser's player has no public API for either, so this module is the one place that knows
// its page (viser pinned exactly, ==1.1.1, in pyproject.toml): the time is the playback
// slider's aria-valuenow, and a seek types the time into the player's time field as a user
// would. tests/browser/test_dashboard.py::test_the_viewer_* checks both on the real client.
"use strict";

const SLIDER = ".mantine-Slider-root [role=slider]";
const TIME_FIELD = "input[inputmode=decimal]";
const CURSOR = "viewer-cursor";

function playerDocument(frame) {
  try {
    return frame.contentDocument; // null before load; throws if ever cross-origin
  } catch {
    return null;
  }
}

/** The viewer's playback time (s), or null while its player is not up. */
export function playerTime(frame) {
  const thumb = playerDocument(frame)?.querySelector(SLIDER);
  const t = thumb ? Number.parseFloat(thumb.getAttribute("aria-valuenow")) : Number.NaN;
  return Number.isFinite(t) ? t : null;
}

/** Seek the viewer to t seconds (the player pauses there, as after a user's seek). */
export function seek(frame, t) {
  const input = playerDocument(frame)?.querySelector(TIME_FIELD);
  if (!input) return false;
  const view = input.ownerDocument.defaultView;
  const setValue = Object.getOwnPropertyDescriptor(view.HTMLInputElement.prototype, "value").set;
  input.focus();
  setValue.call(input, t.toFixed(3));
  input.dispatchEvent(new view.Event("input", { bubbles: true }));
  input.dispatchEvent(new view.KeyboardEvent("keydown", { key: "Enter", code: "Enter", bubbles: true }));
  input.blur();
  return true;
}

const xTitle = (el) => el.layout?.xaxis?.title?.text ?? "";
const subject = (el) => (el.layout?.title?.text ?? "").split(" vs ")[0];

function timePlots(container) {
  return [...container.querySelectorAll(".plot")].filter((el) => /\(s\)$/.test(xTitle(el)));
}

// plots vs crank angle, each with its twin vs time (same signal, same samples)
function anglePlots(container, byTime) {
  const twins = new Map(byTime.map((el) => [subject(el), el]));
  return [...container.querySelectorAll(".plot")]
    .filter((el) => /\(rev\)$/.test(xTitle(el)) && twins.has(subject(el)))
    .map((el) => [el, twins.get(subject(el))]);
}

/** The crank angle travelled at time t, read off a pair of twin plots' first traces. */
function angleAt(angleEl, timeEl, t) {
  const tx = timeEl.data?.[0]?.x, ax = angleEl.data?.[0]?.x;
  if (!tx || !ax || tx.length !== ax.length || tx.length < 2) return null;
  let lo = 0, hi = tx.length - 1;
  if (t <= tx[lo]) return ax[lo];
  if (t >= tx[hi]) return ax[hi];
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (tx[mid] <= t) lo = mid; else hi = mid;
  }
  const w = (t - tx[lo]) / (tx[hi] - tx[lo] || 1);
  return ax[lo] + w * (ax[hi] - ax[lo]);
}

function onScreen(el) {
  const r = el.getBoundingClientRect();
  return r.bottom > 0 && r.top < window.innerHeight;
}

function moveCursor(el, x) {
  const others = (el.layout.shapes || []).filter((s) => s.name !== CURSOR);
  const cursor = {
    name: CURSOR, type: "line", xref: "x", yref: "paper", x0: x, x1: x, y0: 0, y1: 1,
    line: { color: "#555", width: 1 },
  };
  window.Plotly.relayout(el, { shapes: [...others, cursor] });
  el.dataset.cursor = x.toFixed(3);
}

function timeAt(el, ev) {
  // the time under the pointer: Plotly's own pixel-to-data conversion of the x axis
  const xa = el._fullLayout?.xaxis;
  if (!xa) return null;
  const x = xa.p2d(ev.clientX - el.getBoundingClientRect().left - xa._offset);
  return Number.isFinite(x) && x >= xa.range[0] && x <= xa.range[1] ? x : null;
}

function hookClicks(frame, el) {
  if (el.dataset.seeks) return;
  el.dataset.seeks = "1";
  el.addEventListener("click", (ev) => {
    const t = timeAt(el, ev);
    if (t !== null && seek(frame, Math.max(t, 0))) moveCursor(el, Math.max(t, 0));
  });
}

/** Follow the viewer in `frame` on the time plots in `container` (a few times a second). */
export function follow(frame, container, every = 150) {
  let shown = null;
  setInterval(() => {
    const plots = timePlots(container);
    plots.forEach((el) => hookClicks(frame, el));
    const t = playerTime(frame);
    if (t === null || t === shown) return;
    shown = t;
    plots.filter(onScreen).forEach((el) => moveCursor(el, t));
    for (const [el, twin] of anglePlots(container, plots)) {
      const a = onScreen(el) ? angleAt(el, twin, t) : null;
      if (a !== null) moveCursor(el, a);
    }
    frame.dataset.time = t.toFixed(3);
  }, every);
}

const frame = document.getElementById("viewer");
const plots = document.getElementById("result-plots");
if (frame && plots) follow(frame, plots);
window.startlabViewer = { playerTime, seek };
