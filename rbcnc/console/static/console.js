// rbcnc console: follow the live run (Server-Sent Events) and work Continue and Stop.
// Plain JavaScript, no build step, nothing from a CDN.
"use strict";

function post(url, body) {
  return fetch(url, { method: "POST", credentials: "same-origin", body: body,
                      headers: { "X-Requested-With": "rbcnc-console" } })
    .then(function (response) { return response.json(); });
}

function show(id, visible) {
  var element = document.getElementById(id);
  if (element) { element.hidden = !visible; }
}

function text(id, value) {
  var element = document.getElementById(id);
  if (element) { element.textContent = value; }
}

function follow() {
  var live = document.getElementById("live");
  if (!live || live.dataset.active !== "yes" || !window.EventSource) { return; }
  var source = new EventSource("/run/events");
  source.onmessage = function (event) {
    var state = JSON.parse(event.data);
    text("state", state.state);
    document.getElementById("state").className = "badge " + state.state;
    text("index", state.index === null ? "—" : state.index);  // numbered from 0, as the journal and --from-block
    text("total", state.total);
    text("line", state.line || "—");
    text("source", state.source || "");
    var fill = document.getElementById("fill");
    if (fill && state.total) { fill.style.width = Math.round(((state.index || 0) + 1) * 100 / state.total) + "%"; }
    ["Z", "X1", "X2", "U", "P"].forEach(function (axis) {
      if (axis in state.positions) { text("pos-" + axis, state.positions[axis].toFixed(2)); }
      if (state.forces && axis in state.forces) {  // what the drives report (N; N·m for Z)
        text("force-" + axis, axis === "Z" ? state.forces[axis].toFixed(0) : (state.forces[axis] / 1000).toFixed(2));
      }
    });
    show("forces", state.forces && Object.keys(state.forces).length > 0);
    show("continue", state.state === "m0");
    show("hold", state.state === "m0");
    show("pass", state.state === "measure");
    if (state.asking) { text("pass-line", state.asking.line); text("pass-aim", state.asking.aim); }
    live.dataset.version = state.version;
    var table = document.getElementById("live-segments");
    if (table && state.ended) {  // each segment as it ends: its target and formed radius (or the feed sent)
      var body = table.tBodies[0];
      while (body.rows.length > state.ended.length) { body.deleteRow(-1); }
      for (var k = body.rows.length; k < state.ended.length; k++) {
        var s = state.ended[k], row = body.insertRow(-1);
        var cells = [s.line, s.kind, s.target_radius ? s.target_radius.toFixed(1) : "straight",
                     s.radius ? s.radius.toFixed(2) : (s.feed_mm ? s.feed_mm.toFixed(3) : "—"),
                     s.error_pct === null || s.error_pct === undefined ? "—" :
                       (s.error_pct >= 0 ? "+" : "") + s.error_pct.toFixed(2) + " %"];
        cells.forEach(function (value) { row.insertCell(-1).textContent = value; });
      }
    }
    var picture = document.getElementById("part-live");
    var now = Date.now();
    if (picture && (!picture.dataset.drawn || now - Number(picture.dataset.drawn) > 1000)) {
      picture.dataset.drawn = String(now);  // the part as bent so far, redrawn once a second
      picture.src = "/run/part.svg?v=" + state.version;
    }
  };
  source.addEventListener("end", function () {
    source.close();
    window.location.reload();  // the finished run's page: its result, the measurement form or the stop report
  });
}

document.addEventListener("DOMContentLoaded", function () {
  var cont = document.getElementById("continue");
  if (cont) {
    cont.addEventListener("click", function () { cont.disabled = true; post("/run/continue").finally(function () { cont.disabled = false; }); });
  }
  var pass = document.getElementById("pass");
  if (pass) {  // a measured pass: the operator's radius, or none
    var answer = function (radius) {
      var body = new FormData();
      body.append("radius", radius);
      post("/run/measure", body).then(function (reply) {
        text("pass-why", reply.ok ? "" : reply.why);
        if (reply.ok) { document.getElementById("pass-radius").value = ""; }
      });
    };
    pass.addEventListener("submit", function (event) { event.preventDefault(); answer(document.getElementById("pass-radius").value); });
    document.getElementById("pass-skip").addEventListener("click", function () { answer(""); });
  }
  var stop = document.getElementById("stop");
  if (stop) {
    stop.addEventListener("click", function () { post("/run/stop"); });
  }
  follow();
  var list = document.getElementById("programs");
  if (list && list.dataset.pending === "yes") {  // some programs are still being checked: look again soon
    setTimeout(function () {
      var chosen = document.querySelector("form.upload input[type=file]");
      if (!chosen || !chosen.value) { window.location.reload(); }
    }, 700);
  }
});
