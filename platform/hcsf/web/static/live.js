// The live session page: telemetry over the WebSocket /live/ws, drawn with plotly (served
// from the package, never a CDN). Five stacked charts on one time axis: speed, margin g,
// V(x), interventions, I.M. window.hcsfLive counts messages and lag for tests and benchmarks.
"use strict";

(function () {
  const WINDOW_S = 30; // seconds of history shown
  const MAX_POINTS = 30 * WINDOW_S + 60;
  const DRAW_EVERY_MS = 50; // frames arriving meanwhile are drawn together
  const chart = document.getElementById("live-chart");
  if (!chart || typeof Plotly === "undefined") return;

  const rows = [
    { key: "speed", title: "speed (km/h)", scale: 3.6, color: "#0b5cad" },
    { key: "margin", title: "margin g (m)", scale: 1, color: "#1a7f37" },
    { key: "value", title: "V(x)", scale: 1, color: "#8250df" },
    { key: "intervened", title: "intervention", scale: 1, color: "#b42318", shape: "hv" },
    { key: "im", title: "I.M.", scale: 1, color: "#9a6700" },
  ];
  const n = rows.length;
  const gap = 0.03;
  const height = (1 - gap * (n - 1)) / n;
  const layout = {
    margin: { l: 60, r: 10, t: 10, b: 36 },
    showlegend: false,
    xaxis: { title: { text: "session time (s)" }, anchor: "y" + n },
    hovermode: false,
  };
  const traces = rows.map((row, i) => {
    const axis = i === 0 ? "" : String(i + 1);
    const top = 1 - i * (height + gap);
    layout["yaxis" + axis] = {
      title: { text: row.title, font: { size: 11 } },
      domain: [top - height, top],
      zeroline: row.key === "margin" || row.key === "value",
    };
    if (row.key === "intervened") layout["yaxis" + axis].range = [-0.1, 1.1];
    return {
      x: [], y: [], type: "scatter", mode: "lines", xaxis: "x", yaxis: "y" + axis,
      line: { color: row.color, width: 1.5, shape: row.shape || "linear" },
      fill: row.key === "intervened" ? "tozeroy" : "none",
    };
  });
  Plotly.newPlot(chart, traces, layout, { displayModeBar: false, responsive: true, staticPlot: true });

  const stats = (window.hcsfLive = { messages: 0, frameMessages: 0, frames: 0, draws: 0, lags: [], arrivals: [], state: null, opened: null });
  let pending = [];
  let drawing = false;

  function text(id, value) {
    const el = document.getElementById(id);
    if (el) el.textContent = value;
  }

  function show(id, visible) {
    const el = document.getElementById(id);
    if (el) el.hidden = !visible;
  }

  function showState(state) {
    if (!state) return;
    stats.state = state;
    const status = document.getElementById("live-status");
    if (status) {
      status.textContent = state.status;
      status.className = "run-status run-status-" + state.status;
    }
    text("live-message", state.message || "");
    text("live-t", Math.round(state.t));
    text("live-laps", state.laps);
    text("live-failures", state.failures);
    text("live-interventions", state.interventions);
    text("live-late", state.late_ticks);
    const section = document.getElementById("live-session");
    if (section) section.dataset.status = state.status;
    const active = ["countdown", "running", "paused"].includes(state.status);
    show("form-pause", state.status === "countdown" || state.status === "running");
    show("form-resume", state.status === "paused");
    show("form-abort", active);
  }

  function draw() {
    drawing = false;
    if (!pending.length) return;
    const frames = pending;
    pending = [];
    const xs = frames.map((f) => f.t);
    const ys = rows.map((row) =>
      frames.map((f) => {
        const v = f[row.key];
        if (v === null || v === undefined) return null;
        return row.key === "intervened" ? (v ? 1 : 0) : v * row.scale;
      })
    );
    // At most MAX_POINTS per trace: the autoranged time axis shows the last WINDOW_S seconds.
    Plotly.extendTraces(chart, { x: rows.map(() => xs), y: ys }, rows.map((_, i) => i), MAX_POINTS);
    stats.draws += 1;
  }

  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const socket = new WebSocket(scheme + "://" + location.host + "/live/ws");
    socket.onopen = () => {
      stats.opened = performance.now();
      text("live-connection", "telemetry: connected");
    };
    socket.onmessage = (event) => {
      const received = Date.now() / 1000;
      const message = JSON.parse(event.data);
      stats.messages += 1;
      showState(message.state);
      if (message.frames.length) {
        stats.frameMessages += 1;
        stats.frames += message.frames.length;
        const lag = received - message.frames[message.frames.length - 1].wall_time;
        stats.lags.push(lag);
        stats.arrivals.push(received);
        if (stats.lags.length > 2000) {
          stats.lags.shift();
          stats.arrivals.shift();
        }
        pending = pending.concat(message.frames);
        if (!drawing) {
          drawing = true;
          setTimeout(draw, DRAW_EVERY_MS); // a timer, not requestAnimationFrame: a busy or
        } //                                  background tab still keeps its charts current
      }
    };
    socket.onclose = (event) => {
      text("live-connection", event.code === 1008
        ? "telemetry: refused (log in again)"
        : "telemetry: disconnected, reconnecting…");
      if (event.code !== 1008) setTimeout(connect, 1000);
    };
  }
  connect();
})();
