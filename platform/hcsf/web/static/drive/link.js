// The drive view's link to the rig, in a worker of its own (drive.js starts it): the WebSocket,
// its keep-alive and its watchdog run on this worker's timers, so a page whose main thread is
// stalled by rendering (software WebGL on a loaded CPU: seconds) neither goes silent to the
// server nor takes the server for gone. What is lost is then the network or the server, never
// the page's own pace. The page posts {type: "input", u, ts} and {type: "stats", fps}; the
// worker numbers the inputs (seq), sends them, and posts back every server message and
// {type: "link", up} when the link goes down or comes back. See docs/drive.md.
const SILENT_AFTER_MS = 2000;  // the server sends at least every 250 ms; silence = lost link
const RECONNECT_MS = 1000;
const KEEPALIVE_MS = 200;      // a stats message: the page lives (never an input: see below)

let url = null, socket = null, lastHeard = 0, refused = false, seq = 0, fps = 0;

onmessage = (e) => {
  const msg = e.data;
  if (msg.type === "start") {
    url = msg.url;
    connect();
    setInterval(keepAlive, KEEPALIVE_MS);
    setInterval(watchdog, 200);
  } else if (msg.type === "input") {
    // Only the page's own readings are inputs: a stalled page sends none, and the server's
    // LiveInput counts its ticks as stale (never a repeated old reading passed off as new).
    send({ type: "input", seq: seq++, u: msg.u, ts: msg.ts });
  } else if (msg.type === "stats") {
    fps = msg.fps;
    send({ type: "stats", fps });
  }
};

function send(message) {
  if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(message));
}

function keepAlive() {
  send({ type: "stats", fps });
}

function connect() {
  if (refused) return;
  const ws = new WebSocket(url);
  socket = ws;
  lastHeard = performance.now();
  ws.onopen = () => postMessage({ type: "link", up: true });
  ws.onmessage = (e) => {
    lastHeard = performance.now();
    const msg = JSON.parse(e.data);
    if (msg.type === "refused") refused = true;
    postMessage(msg);
  };
  ws.onclose = () => {
    if (socket !== ws) return;
    socket = null;
    if (refused) return;
    postMessage({ type: "link", up: false });
    setTimeout(connect, RECONNECT_MS);
  };
}

function watchdog() {
  const ws = socket, now = performance.now();
  if (ws && ws.readyState === WebSocket.OPEN && now - lastHeard > SILENT_AFTER_MS) {
    socket = null;
    postMessage({ type: "link", up: false, at: performance.timeOrigin + now });
    try { ws.close(4408, "nothing heard from the server"); } catch (_) { /* closing anyway */ }
    setTimeout(connect, RECONNECT_MS);
  }
}
