// The fly page: shows what the agent holds (view, target, own trail) and sends the person's actions.
"use strict";
const ACTIONS = [["Go Forward", "w"], ["Go Left", "a"], ["Go Right", "d"], ["Turn Left", "q"],
                 ["Turn Right", "e"], ["Go Up", "r"], ["Go Down", "f"], ["Stop", "x"]];
let S = null, busy = false, shownFrame = "", shownTarget = 0;
const $ = (id) => document.getElementById(id);

function button(name, key) {
  const b = document.createElement("button");
  b.innerHTML = `${name} <kbd>${key.toUpperCase()}</kbd>`;
  b.dataset.action = name;
  if (name === "Stop") b.className = "stop";
  b.onclick = () => act(name);
  return b;
}
ACTIONS.forEach(([n, k]) => $("keys").appendChild(button(n, k)));
document.addEventListener("keydown", (ev) => {
  if (ev.repeat || ev.ctrlKey || ev.metaKey || ev.altKey) return;
  const hit = ACTIONS.find(([, k]) => k === ev.key.toLowerCase());
  if (hit) { ev.preventDefault(); act(hit[0]); }
});

function notice(html) { $("notice").hidden = false; $("notice").innerHTML = html; }

function drawMap(s) {
  const c = $("map"), g = c.getContext("2d"), [x0, x1, y0, y1] = s.bounds;
  const k = Math.min((c.width - 20) / (x1 - x0), (c.height - 20) / (y1 - y0));
  const px = (x) => 10 + (x - x0) * k, py = (y) => c.height - 10 - (y - y0) * k;
  g.clearRect(0, 0, c.width, c.height);
  g.strokeStyle = "#889"; g.strokeRect(px(x0), py(y1), (x1 - x0) * k, (y1 - y0) * k);
  g.strokeStyle = "#2a6fdb"; g.lineWidth = 2; g.beginPath();
  s.trail.forEach((p, i) => (i ? g.lineTo(px(p[0]), py(p[1])) : g.moveTo(px(p[0]), py(p[1]))));
  g.stroke();
  g.fillStyle = "#1e8449"; g.beginPath(); g.arc(px(s.start[0]), py(s.start[1]), 4, 0, 7); g.fill();
  const last = s.trail[s.trail.length - 1];
  if (last) {  // the UAV and its heading
    const a = last[3] * Math.PI / 180, x = px(last[0]), y = py(last[1]);
    g.fillStyle = "#c0392b"; g.beginPath();
    g.moveTo(x + 9 * Math.cos(a), y - 9 * Math.sin(a));
    g.lineTo(x + 5 * Math.cos(a + 2.4), y - 5 * Math.sin(a + 2.4));
    g.lineTo(x + 5 * Math.cos(a - 2.4), y - 5 * Math.sin(a - 2.4)); g.fill();
  }
}

function render() {
  document.body.dataset.state = S.state;
  $("flying").hidden = S.state !== "flying";
  if (S.state === "flying") {
    $("notice").hidden = true;
    document.body.dataset.step = S.step;
    const src = `/api/fly/view?episode=${S.episode}&step=${S.step}`;
    if (src !== shownFrame) { $("view").src = src; shownFrame = src; }
    if (shownTarget !== S.episode) { $("target").src = `/api/fly/target?episode=${S.episode}`; shownTarget = S.episode; }
    $("text").textContent = S.text;
    $("step").textContent = S.step; $("limit").textContent = S.limit;
    const last = S.trail[S.trail.length - 1];
    $("alt").textContent = last ? last[2].toFixed(1) : "?";
    $("difficulty").textContent = S.difficulty;
    $("message").textContent = S.message || "";
    drawMap(S);
  } else if (S.state === "over") {
    const o = S.outcome, d = (v) => (v === null || v === undefined ? "?" : v.toFixed(1));
    notice(`<div class="big ${o.success ? "ok" : "bad"}" id="outcome">${o.success ? "Success" : "Not a success"}: ${o.outcome || ""}</div>
      <p>task ${S.task}: ${o.steps} steps, final distance ${d(o.final_distance)} m, nearest ${d(o.nearest_distance)} m
      ${o.error ? "<br>error: " + o.error : ""}</p><button id="next" onclick="nextTask()">Next task</button>`);
  } else if (S.state === "judging") {
    notice("The episode is over; the evaluator is judging it...");
  } else if (S.state === "done") {
    notice(`<div class="big" id="done">This run has ended.</div><p>Every task is done, or avos was stopped (run it again with the
      same hydra.run.dir to go on). Results are in results.jsonl; see <a href="/replay">the replay</a>.</p>`);
  } else {
    notice(`Waiting for the next task (people flying now: ${S.others_flying})...`);
  }
}

async function refresh() {
  try {
    const r = await fetch("/api/fly/state");
    S = await r.json();
    render();
  } catch (e) { notice(`<span class="error">the server is gone (${e})</span>`); document.body.dataset.state = "gone"; }
}

async function act(name) {
  if (!S || S.state !== "flying" || busy) return;
  busy = true;
  try {
    const r = await fetch("/api/fly/act", {method: "POST", headers: {"Content-Type": "application/json"},
                          body: JSON.stringify({episode: S.episode, step: S.step, action: name})});
    const j = await r.json();
    if (r.ok) { S = j; render(); } else { $("message").textContent = j.error; await refresh(); }
  } finally { busy = false; }
}

async function nextTask() {
  const r = await fetch("/api/fly/next", {method: "POST"});
  S = await r.json(); render();
}

refresh();
setInterval(() => { if (!busy) refresh(); }, 1000);
