// Drag-and-drop upload of many files at once: each file is posted on its own (the server
// imports it whole or refuses it whole) and its row — what was read, or the reader's error —
// is added to the recordings table.
"use strict";

const drop = document.getElementById("drop");
const input = document.getElementById("file-input");
const rows = document.querySelector("#recordings tbody");
const csrf = document.querySelector('meta[name="csrf-token"]').content;

async function send(file) {
  const body = new FormData();
  body.append("file", file, file.name);
  const r = await fetch(input.dataset.upload, {
    method: "POST",
    body,
    credentials: "same-origin",
    headers: { "X-CSRF-Token": csrf },
  });
  const html = await r.text();
  const tmp = document.createElement("tbody");
  tmp.innerHTML = html;
  const row = tmp.querySelector("tr");
  if (row) rows.append(row);
}

async function sendAll(files) {
  drop.classList.add("busy");
  drop.setAttribute("aria-busy", "true");
  for (const f of files) await send(f); // one after the other: rows in the files' order
  drop.classList.remove("busy");
  drop.removeAttribute("aria-busy");
  drop.dispatchEvent(new CustomEvent("uploaded", { bubbles: true, detail: { count: files.length } }));
}

drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
drop.addEventListener("dragleave", () => drop.classList.remove("over"));
drop.addEventListener("drop", (e) => {
  e.preventDefault();
  drop.classList.remove("over");
  sendAll([...e.dataTransfer.files]);
});
drop.addEventListener("keydown", (e) => {
  if (e.key === "Enter" || e.key === " ") { e.preventDefault(); input.click(); }
});
input.addEventListener("change", () => { sendAll([...input.files]); input.value = ""; });
