// The adapter between viser's playback client (same-origin iframe) and the result page's
// plots: a cursor on every plot vs time follows the viewer's time, and clicking such a plot
// seeks the viewer. viser's player has no public API for either, so this module is the one
// place that knows its page (viser pinned exactly, ==1.1.1, in pyproject.toml): the time is
// the playback slider's aria-valuenow, and a seek types the time into the player's time
// field as a user would. tests/browser/test_viewer.py checks both against the real client.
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

function timePlots(container) {
  return [...container.querySelectorAll(".plot")].filter(
    (el) => el.layout && /\(s\)$/.test(el.layout.xaxis?.title?.text ?? ""),
  );
}

function onScreen(el) {
  const r = el.getBoundingClientRect();
  return r.bottom > 0 && r.top < window.innerHeight;
}

function moveCursor(el, t) {
  const others = (el.layout.shapes || []).filter((s) => s.name !== CURSOR);
  const cursor = {
    name: CURSOR, type: "line", xref: "x", yref: "paper", x0: t, x1: t, y0: 0, y1: 1,
    line: { color: "#555", width: 1 },
  };
  window.Plotly.relayout(el, { shapes: [...others, cursor] });
  el.dataset.cursor = t.toFixed(3);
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
    frame.dataset.time = t.toFixed(3);
  }, every);
}

const frame = document.getElementById("viewer");
const plots = document.getElementById("result-plots");
if (frame && plots) follow(frame, plots);
window.startlabViewer = { playerTime, seek };
