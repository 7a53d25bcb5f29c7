// The questionnaire tablet: every tap is saved at once through the JSON API (docs/web.md).
//
// Each tap gets its own random id; the server stores an id once, so a retry after a dropped
// connection is harmless, and a late retry never undoes a newer tap. Taps not yet confirmed
// are kept in localStorage and sent again after a reload or a reopened tab, one request at
// a time, in the order tapped. Without this script the page is a plain form (Submit).
"use strict";
(function () {
  const form = document.getElementById("questionnaire");
  if (!form || !window.fetch) return;
  const token = form.dataset.token;
  const session = form.dataset.session;
  const api = "/api/v1/tablet/questionnaires/" + encodeURIComponent(session);
  const headers = { "Authorization": "Bearer " + token, "Content-Type": "application/json" };
  const storeKey = "hcsf-pending:" + location.pathname;
  const status = document.getElementById("save-status");
  let pending = load();  // [{item, rating, id}], oldest first, at most one per item
  let sending = false;
  let failures = 0;

  function load() {
    try { return JSON.parse(localStorage.getItem(storeKey) || "[]"); } catch (e) { return []; }
  }
  function keep() {
    try { localStorage.setItem(storeKey, JSON.stringify(pending)); } catch (e) { /* private mode */ }
  }
  function newId() {  // crypto.randomUUID needs a secure context; plain HTTP on the lab network has none
    const bytes = new Uint8Array(16);
    crypto.getRandomValues(bytes);
    return Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
  }
  function fieldset(item) { return document.getElementById("item-" + item); }
  function mark(item, state) {
    const box = fieldset(item);
    if (!box) return;
    box.classList.toggle("pending", state === "pending");
    box.classList.toggle("stored", state === "stored");
    if (state === "stored") box.classList.remove("missing");
  }
  function say(text, offline) {
    status.textContent = text;
    status.classList.toggle("offline", !!offline);
  }

  function tapped(item, rating) {
    pending = pending.filter((p) => p.item !== item);
    pending.push({ item: item, rating: rating, id: newId() });
    keep();
    mark(item, "pending");
    send();
  }

  async function send() {
    if (sending) return;
    sending = true;
    while (pending.length) {
      const tap = pending[0];
      let response;
      try {
        response = await fetch(api + "/answers/" + encodeURIComponent(tap.item), {
          method: "PUT", headers: headers, credentials: "omit",
          body: JSON.stringify({ rating: tap.rating, answer_id: tap.id }),
        });
      } catch (e) {
        response = null;  // no connection
      }
      if (response && response.ok) {
        failures = 0;
        if (pending[0] === tap) pending.shift();
        keep();
        if (!pending.some((p) => p.item === tap.item)) mark(tap.item, "stored");
        continue;
      }
      if (response && response.status >= 400 && response.status < 500 && response.status !== 408 && response.status !== 429) {
        const detail = await reason(response);
        pending = pending.filter((p) => p !== tap);  // refused: sending it again cannot help
        keep();
        mark(tap.item, "");
        say(detail + (response.status === 409 ? " Reloading…" : ""), true);
        if (response.status === 409) setTimeout(() => location.reload(), 1500);
        sending = false;
        return;
      }
      failures += 1;
      say("Not saved yet: no connection. Keep answering; your answers are kept on this tablet and sent when the connection is back.", true);
      await new Promise((done) => setTimeout(done, Math.min(8000, 500 * 2 ** Math.min(failures, 4))));
    }
    sending = false;
    say("All answers saved.");
  }

  async function reason(response) {
    try { return (await response.json()).detail || response.statusText; } catch (e) { return response.statusText; }
  }

  async function finish(event) {
    event.preventDefault();
    say("Saving…");
    send();
    while (sending) await new Promise((done) => setTimeout(done, 100));  // taps first, in order
    if (pending.length) return;  // one was refused: its message is shown
    let response;
    try {
      response = await fetch(api + "/finish", { method: "POST", headers: headers, credentials: "omit" });
    } catch (e) {
      say("No connection: tap Finish again in a moment. Your answers are kept.", true);
      return;
    }
    if (response.ok) {
      localStorage.removeItem(storeKey);
      location.reload();  // the server shows the done screen
      return;
    }
    const body = await response.json().catch(() => ({}));
    for (const item of body.missing || []) fieldset(item).classList.add("missing");
    say(body.missing ? "Please answer every statement (marked in red)." : (body.detail || "Not finished."), true);
    const first = (body.missing || [])[0];
    if (first) fieldset(first).scrollIntoView({ behavior: "smooth", block: "center" });
  }

  for (const tap of pending) {  // taps from before a reload: show them, then send them
    const input = form.querySelector('input[name="' + CSS.escape(tap.item) + '"][value="' + tap.rating + '"]');
    if (input) { input.checked = true; mark(tap.item, "pending"); }
  }
  form.addEventListener("change", (event) => {
    const input = event.target;
    if (input.type === "radio") tapped(input.name, Number(input.value));
  });
  form.addEventListener("submit", finish);
  window.addEventListener("online", send);
  if (pending.length) send();
})();
