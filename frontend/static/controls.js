// Small behaviours of controls, declared in the markup (no inline handlers: the pages'
// Content-Security-Policy runs only StartLab's own script files):
//   <select data-navigate="/url?x=">   a choice opens the URL with the value appended
//   <form data-autosubmit>             a change of any field submits the form
"use strict";

document.addEventListener("change", (ev) => {
  const el = ev.target;
  if (el instanceof HTMLSelectElement && el.dataset.navigate !== undefined) {
    location.href = el.dataset.navigate + encodeURIComponent(el.value);
    return;
  }
  const form = el.closest?.("form[data-autosubmit]");
  if (form) form.requestSubmit();
});
