// The questionnaire tablet: every tap is saved at once through the JSON API (docs/web.md).
//
// Each tap gets its own random id; the server stores an id once, so a retry after a dropped
// connection is harmless. Each tap also says which tablet made it (this browser's device id
// of the link) and how long ago it was made when it is sent (`age_ms`, on this tablet's own
// clock: tablets whose clocks disagree are still ordered alike), so the server keeps the
// last tap by time even when another tablet's older tap arrives later. Every tap is sent,
// a tap on the answer already shown included (a stale screen must not swallow it); taps not
// yet confirmed are kept in localStorage and sent again after a reload or a reopened tab,
// one request at a time, in the order tapped. Every reply, and a poll every 2 s, brings the
// stored answers: an item with no tap of this tablet on the way shows the stored one at
// once. Without this script the page is a plain form (Submit).
"use strict";
(function () {
  const form = document.getElementById("questionnaire");
  if (!form || !window.fetch) return;
  const token = form.dataset.token;
  const session = form.dataset.session;
  const api = "/api/v1/tablet/questionnaires/" + encodeURIComponent(session);
  const headers = { "Authorization": "Bearer " + token, "Content-Type": "application/json" };
  const storeKey = "hcsf-pending:" + location.pathname;
  const deviceKey = "hcsf-device:" + location.pathname;
  const status = document.getElementById("save-status");
  const POLL_MS = 2000;
  let device = remembered(deviceKey) || form.dataset.device;
  let pending = load();  // [{item, rating, id, at}], oldest first: every tap, in the order tapped
  let sending = false;
  let finishing = false;
  let failures = 0;
  let epoch = 0;  // counts confirmed taps: a poll that saw fewer is out of date
  let wake = null;

  function remembered(key) { try { return localStorage.getItem(key); } catch (e) { return null; } }
  function remember(key, value) { try { localStorage.setItem(key, value); } catch (e) { /* private mode */ } }
  function load() {
    try { return JSON.parse(remembered(storeKey) || "[]"); } catch (e) { return []; }
  }
  function keep() { remember(storeKey, JSON.stringify(pending)); }
  function clock() { return performance.timeOrigin + performance.now(); }  // this tablet's ms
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
  function choose(item, rating) {
    const box = fieldset(item);
    if (!box) return;
    for (const input of box.querySelectorAll('input[type="radio"]')) input.checked = Number(input.value) === rating;
  }
  function pause(ms) {  // a wait the "online" event cuts short
    return new Promise((done) => {
      const timer = setTimeout(done, ms);
      wake = () => { clearTimeout(timer); done(); };
    });
  }

  // The stored answers, on every item this tablet has no tap on the way for; true if the
  // screen showed something else (another tablet answered since).
  function show(answers) {
    let changed = false;
    for (const box of form.querySelectorAll("fieldset.item")) {
      const item = box.dataset.item;
      if (pending.some((p) => p.item === item)) continue;
      const checked = box.querySelector("input:checked");
      const shown = checked ? Number(checked.value) : undefined;
      if (shown !== answers[item]) { choose(item, answers[item]); changed = true; }
      mark(item, answers[item] !== undefined ? "stored" : "");
    }
    return changed;
  }

  function tapped(item, rating) {
    pending.push({ item: item, rating: rating, id: newId(), at: clock() });
    keep();
    mark(item, "pending");
    send();
  }

  async function send() {
    if (sending) return;
    sending = true;
    let changed = false;
    while (pending.length) {
      const tap = pending[0];
      const age = Math.max(0, Math.round(clock() - (tap.at === undefined ? clock() : tap.at)));
      let response;
      try {
        response = await fetch(api + "/answers/" + encodeURIComponent(tap.item), {
          method: "PUT", headers: headers, credentials: "omit",
          body: JSON.stringify({ rating: tap.rating, answer_id: tap.id, device_id: device, age_ms: age }),
        });
      } catch (e) {
        response = null;  // no connection
      }
      if (response && response.ok) {
        failures = 0;
        epoch += 1;
        const body = await response.json().catch(() => null);
        if (pending[0] === tap) pending.shift();
        keep();
        if (body) changed = show(body.answers) || changed;
        continue;
      }
      if (response && response.status === 403 && device !== form.dataset.device) {
        device = form.dataset.device;  // a device id kept from before is not the link's: use the page's
        remember(deviceKey, device);
        form.dataset.tablet = device;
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
      await pause(Math.min(8000, 500 * 2 ** Math.min(failures, 4)));
    }
    sending = false;
    say(changed ? "All answers saved. An answer given on another tablet is shown; the latest tap counts." : "All answers saved.");
  }

  async function reason(response) {
    try { return (await response.json()).detail || response.statusText; } catch (e) { return response.statusText; }
  }

  // What is stored now (another tablet may have answered): shown at once, or the done
  // screen once the questionnaire was finished elsewhere.
  async function poll() {
    if (sending || finishing || pending.length || document.hidden) return;
    const seen = epoch;
    let response;
    try {
      response = await fetch("/api/v1/tablet", { headers: headers, credentials: "omit" });
    } catch (e) {
      return;
    }
    if (!response.ok) return;
    const body = await response.json().catch(() => null);
    if (!body || seen !== epoch || sending || pending.length) return;
    if (body.finished) { location.reload(); return; }
    if (show(body.answers)) say("An answer given on another tablet is shown; the latest tap counts.");
  }

  async function finish(event) {
    event.preventDefault();
    finishing = true;
    say("Saving…");
    send();
    while (sending) await new Promise((done) => setTimeout(done, 100));  // taps first, in order
    if (pending.length) { finishing = false; return; }  // one was refused: its message is shown
    let response;
    try {
      response = await fetch(api + "/finish", { method: "POST", headers: headers, credentials: "omit" });
    } catch (e) {
      finishing = false;
      say("No connection: tap Finish again in a moment. Your answers are kept.", true);
      return;
    }
    if (response.ok) {
      localStorage.removeItem(storeKey);
      location.reload();  // the server shows the done screen
      return;
    }
    finishing = false;
    const body = await response.json().catch(() => ({}));
    for (const item of body.missing || []) fieldset(item).classList.add("missing");
    say(body.missing ? "Please answer every statement (marked in red)." : (body.detail || "Not finished."), true);
    const first = (body.missing || [])[0];
    if (first) fieldset(first).scrollIntoView({ behavior: "smooth", block: "center" });
  }

  remember(deviceKey, device);
  form.dataset.tablet = device;  // which tablet this is, for whoever reads the page (and tests)
  for (const tap of pending) {  // taps from before a reload: show them, then send them
    choose(tap.item, tap.rating);
    mark(tap.item, "pending");
  }
  form.addEventListener("click", (event) => {  // a click, not a change: a tap on the answer shown counts too
    const input = event.target;
    if (input.type === "radio") tapped(input.name, Number(input.value));
  });
  form.addEventListener("submit", finish);
  window.addEventListener("online", () => { if (wake) wake(); send(); });
  document.addEventListener("visibilitychange", poll);
  setInterval(poll, POLL_MS);
  if (pending.length) send();
})();
