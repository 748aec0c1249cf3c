// The replay page: runs and sweeps under the outputs roots, a run's tables and episodes, and one
// episode (or two of the same task) step by step. Routes live in the URL hash.
"use strict";
const $ = (id) => document.getElementById(id);
const esc = (s) => String(s ?? "").replace(/[&<>"]/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]));
const num = (v, d = 1) => (v === null || v === undefined ? "-" : Number(v).toFixed(d));
const ci = (v, c) => num(v) + (c ? ` [${num(c[0])}, ${num(c[1])}]` : "");
const q = (o) => new URLSearchParams(o).toString();
async function get(url) {
  const r = await fetch(url), j = await r.json();
  if (!r.ok) throw new Error(j.error || r.statusText);
  return j;
}
function table(el, head, rows) {
  el.innerHTML = "<tr>" + head.map((h) => `<th>${esc(h)}</th>`).join("") + "</tr>" +
    rows.map((r) => "<tr>" + r.map((c) => `<td>${c}</td>`).join("") + "</tr>").join("");
}

async function loadList() {
  const L = await get("/api/runs");
  $("roots").textContent = "serving " + L.roots.join(", ");
  table($("runs"), ["run", "agent", "n", "SR"], L.runs.map((r) =>
    [`<a href="#${q({run: r.path, root: r.root})}">${esc(r.path)}</a>`, esc(r.agent), r.n ?? "", num(r.SR)]));
  table($("sweeps"), ["sweep"], L.sweeps.map((s) => [`<a href="#${q({sweep: s.path, root: s.root})}">${esc(s.path)}</a>`]));
  if (!L.runs.length) $("runs").innerHTML = "<tr><td>no run dir (results.jsonl) under the roots</td></tr>";
  if (!L.sweeps.length) $("sweeps").innerHTML = "<tr><td>none</td></tr>";
}

const GROUPS = ["easy", "medium", "hard", "total"];
const OUTCOMES = ["success", "false_stop", "seen_not_stopped", "near_not_seen", "never_near", "error", "unknown"];
let runState = null;

async function showRun(root, path) {
  const R = await get("/api/run?" + q({root, path}));
  const m = R.metrics, g = m.groups;
  const metricRow = (name, s) => [name, s.n ?? 0, ci(s.SR, s.SR_ci), num(s.MSS), num(s.SPL), num(s.NE)];
  $("content").innerHTML = `<div class="card"><h2 id="run-title">${esc(path)}</h2>
    <p>agent <b>${esc(R.config.agent || m.agent)}</b>, simulator ${esc(R.config.simulator)}, dataset ${esc(R.config.dataset)},
    protocol ${esc(m.protocol)}; ${m.n_episodes} episodes (${m.n_errors} errors)${m.privileged_perception ? "; † ground-truth perception" : ""}</p>
    <h3>Metrics</h3><table id="metrics"></table><h3>Failure breakdown</h3><table id="fails"></table>
    <h3>Per category</h3><table id="cats"></table>
    <h3>Episodes</h3><div>outcome <select id="f-outcome"></select> difficulty <select id="f-difficulty"></select>
    category <select id="f-category"></select> <span id="shown"></span></div><table id="episodes"></table></div>`;
  table($("metrics"), ["group", "n", "SR [95% CI]", "MSS", "SPL", "NE"], GROUPS.map((k) => metricRow(k, g[k] || {})));
  table($("fails"), ["group", ...OUTCOMES], GROUPS.map((k) => [k, ...OUTCOMES.map((o) => ((g[k] || {}).failures?.counts || {})[o] ?? 0)]));
  table($("cats"), ["category", "n", "SR [95% CI]", "MSS", "SPL", "NE"], Object.entries(m.by_category || {}).map(([c, s]) => metricRow(c, s)));
  runState = {root, path, episodes: R.episodes, sort: "task_id", desc: false};
  for (const f of ["outcome", "difficulty", "category"]) {
    const vals = [...new Set(R.episodes.map((e) => e[f]))].filter((v) => v !== null).sort();
    $("f-" + f).innerHTML = `<option value="">all</option>` + vals.map((v) => `<option>${esc(v)}</option>`).join("");
    $("f-" + f).onchange = episodesTable;
  }
  episodesTable();
}

function episodesTable() {
  const S = runState, cols = ["task_id", "difficulty", "category", "outcome", "steps", "final_distance", "nearest_distance", "spl"];
  let eps = S.episodes.filter((e) => ["outcome", "difficulty", "category"].every((f) => !$("f-" + f).value || String(e[f]) === $("f-" + f).value));
  eps = eps.slice().sort((a, b) => {
    const x = a[S.sort], y = b[S.sort];
    const c = typeof x === "number" && typeof y === "number" ? x - y : String(x ?? "").localeCompare(String(y ?? ""), undefined, {numeric: true});
    return S.desc ? -c : c;
  });
  $("shown").textContent = `${eps.length} of ${S.episodes.length} shown; click a header to sort`;
  table($("episodes"), cols, eps.map((e) => [`<a href="#${q({run: S.path, root: S.root, task: e.task_id})}">${esc(e.task_id)}</a>`,
    esc(e.difficulty), esc(e.category), `<span class="${e.success ? "ok" : "bad"}">${esc(e.outcome)}</span>`, e.steps,
    num(e.final_distance), num(e.nearest_distance), num(e.spl, 3)]));
  [...$("episodes").querySelectorAll("th")].forEach((th, i) => th.onclick = () => {
    S.desc = S.sort === cols[i] ? !S.desc : false; S.sort = cols[i]; episodesTable();
  });
}

async function showSweep(root, path) {
  const W = await get("/api/sweep?" + q({root, path}));
  $("content").innerHTML = `<div class="card"><h2>${esc(path)}</h2><table id="members"></table><div id="tables"></div></div>`;
  table($("members"), ["run", "n", "SR [95% CI]", "MSS", "SPL", "NE", "error"], W.runs.map((r) => [
    r.path ? `<a href="#${q({run: r.path, root})}">${esc(r.label)}</a>` : esc(r.label), r.total.n ?? "", ci(r.total.SR, r.total.SR_ci),
    num(r.total.MSS), num(r.total.SPL), num(r.total.NE), esc(r.error)]));
  $("tables").innerHTML = Object.entries(W.tables).map(([n, t]) => `<h3>${esc(n)}</h3><pre>${esc(t)}</pre>`).join("");
}

// ---- one episode ----
function panel(el, E, label) {
  const tr = E.record.trace || [], t = E.task;
  el.innerHTML = `<div class="card"><h3>${esc(label)}</h3>
    <div>${E.render.ok ? "" : `<span class="msg">${esc(E.render.why)}</span>`}</div>
    <img class="frame" alt="re-rendered view"><div class="step-info"></div>
    <div class="row"><canvas class="traj" width="220" height="220"></canvas><canvas class="dist" width="212" height="160"></canvas></div></div>`;
  const img = el.querySelector(".frame"), info = el.querySelector(".step-info");
  const poses = [t.start ? [...t.start, 0] : null, ...tr.map((s) => s.pose)].filter(Boolean);
  const dists = tr.map((s) => s.distance);
  const nearest = dists.length ? dists.indexOf(Math.min(...dists)) + 1 : 0;
  if (!E.render.ok) img.hidden = true;
  return (k) => {
    if (E.render.ok) img.src = "/api/frame?" + q({root: E.root, path: E.path, task: E.record.task_id, t: Math.min(k, tr.length)});
    img.dataset.step = k;
    const s = tr[k - 1];
    const extra = s ? Object.entries(s).filter(([n]) => !["t", "action", "pose", "moved", "refused", "identified", "distance", "target_in_view", "counters", "info"].includes(n)) : [];
    const said = s && s.info ? Object.entries(s.info).map(([n, v]) => `${esc(n)} ${esc(typeof v === "string" ? v : JSON.stringify(v))}`) : [];
    info.innerHTML = !s ? `step 0: the start` :
      `step ${s.t}: <b>${esc(s.action)}</b>${s.refused ? ` (refused: ${esc(s.refused)})` : ""}${s.identified ? " (target identified)" : ""};
       distance ${num(s.distance)} m${s.target_in_view ? ", target in view" : ""}; pose ${s.pose.map((v) => num(v)).join(", ")}` +
      (said.length ? `<br>the planner: ${said.join("; ")}` : "") +
      extra.map(([n, v]) => `<br>${esc(n)}: ${esc(typeof v === "string" ? v : JSON.stringify(v))}`).join("");
    drawTraj(el.querySelector(".traj"), t, poses, Math.min(k, poses.length - 1), nearest);
    drawDist(el.querySelector(".dist"), dists, k);
  };
}

function drawTraj(c, t, poses, k, nearest) {
  const g = c.getContext("2d"), pts = poses.map((p) => [p[0], p[1]]);
  if (t.target) pts.push(t.target);
  let [x0, x1, y0, y1] = t.bounds || [Math.min(...pts.map((p) => p[0])), Math.max(...pts.map((p) => p[0])),
                                       Math.min(...pts.map((p) => p[1])), Math.max(...pts.map((p) => p[1]))];
  const k2 = Math.min((c.width - 20) / Math.max(x1 - x0, 1), (c.height - 20) / Math.max(y1 - y0, 1));
  const px = (x) => 10 + (x - x0) * k2, py = (y) => c.height - 10 - (y - y0) * k2;
  g.clearRect(0, 0, c.width, c.height);
  if (t.bounds) { g.strokeStyle = "#889"; g.strokeRect(px(x0), py(y1), (x1 - x0) * k2, (y1 - y0) * k2); }
  g.strokeStyle = "#2a6fdb"; g.lineWidth = 2; g.beginPath();
  poses.forEach((p, i) => (i ? g.lineTo(px(p[0]), py(p[1])) : g.moveTo(px(p[0]), py(p[1])))); g.stroke();
  const dot = (p, col, r) => { g.fillStyle = col; g.beginPath(); g.arc(px(p[0]), py(p[1]), r, 0, 7); g.fill(); };
  dot(poses[0], "#1e8449", 5);
  if (t.target) dot(t.target, "#c0392b", 6);
  if (nearest && poses[nearest]) { g.strokeStyle = "#e67e22"; g.beginPath(); g.arc(px(poses[nearest][0]), py(poses[nearest][1]), 7, 0, 7); g.stroke(); }
  dot(poses[k], "#000", 4);
  g.fillStyle = "#333"; g.font = "11px sans-serif";
  g.fillText("start green, target red, nearest orange", 10, 12);
}

function drawDist(c, d, k) {
  const g = c.getContext("2d"); g.clearRect(0, 0, c.width, c.height);
  if (!d.length) return;
  const hi = 1.15 * Math.max(...d, 20), px = (i) => 30 + i * (c.width - 40) / Math.max(d.length, 1), py = (v) => c.height - 15 - v * (c.height - 30) / hi;
  g.strokeStyle = "#aaa"; g.setLineDash([4, 3]); g.beginPath(); g.moveTo(30, py(20)); g.lineTo(c.width - 10, py(20)); g.stroke(); g.setLineDash([]);
  g.strokeStyle = "#2a6fdb"; g.beginPath(); d.forEach((v, i) => (i ? g.lineTo(px(i + 1), py(v)) : g.moveTo(px(1), py(v)))); g.stroke();
  g.strokeStyle = "#c0392b"; g.beginPath(); g.moveTo(px(k), 5); g.lineTo(px(k), c.height - 15); g.stroke();
  g.fillStyle = "#333"; g.font = "11px sans-serif"; g.fillText("distance to target (m); dashed: 20 m", 30, 12);
}

let timer = null;
async function showEpisode(root, path, task, other) {
  const E = await get("/api/episode?" + q({root, path, task}));
  const r = E.record, n = (r.trace || []).length;
  const B = other ? await get("/api/episode?" + q({root: other.split(":")[0], path: other.split(":").slice(1).join(":"), task})) : null;
  const steps = Math.max(n, B ? (B.record.trace || []).length : 0);
  $("content").innerHTML = `<div class="card"><h2>task ${esc(task)} <a href="#${q({run: path, root})}">(run ${esc(path)})</a></h2>
    <div class="row"><img class="target" src="/api/target_image?${q({root, path, task})}" alt="target" onerror="this.hidden=true">
    <div><p>${esc(E.task.text)}</p><p class="${r.success ? "ok" : "bad"} big">${esc(r.outcome)}: ${r.steps} steps, final ${num(r.final_distance)} m,
    nearest ${num(r.nearest_distance)} m</p>
    <p><button id="play">play</button> step <input id="slider" type="range" min="0" max="${steps}" value="0"> <b id="k">0</b>/${steps}
    &nbsp; compare with <select id="compare"><option value="">-</option>${E.same_task.map((o) =>
      `<option value="${o.root}:${esc(o.path)}" ${other === `${o.root}:${o.path}` ? "selected" : ""}>${esc(o.agent)}: ${esc(o.path)}</option>`).join("")}</select></p></div></div></div>
    <div class="row"><div id="pa"></div><div id="pb"></div></div>`;
  const sets = [panel($("pa"), E, `${r.agent}: ${path}`)];
  if (B) sets.push(panel($("pb"), B, `${B.record.agent}: ${B.path}`));
  const go = (k) => { $("slider").value = k; $("k").textContent = k; document.body.dataset.step = k; sets.forEach((f) => f(k)); };
  $("slider").oninput = () => go(+$("slider").value);
  $("compare").onchange = () => { location.hash = q({run: path, root, task, ...($("compare").value ? {b: $("compare").value} : {})}); };
  $("play").onclick = () => {
    if (timer) { clearInterval(timer); timer = null; $("play").textContent = "play"; return; }
    if (+$("slider").value >= steps) go(0);
    $("play").textContent = "pause";
    timer = setInterval(() => { const k = +$("slider").value + 1; if (k > steps) { clearInterval(timer); timer = null; $("play").textContent = "play"; } else go(k); }, 700);
  };
  go(0);
}

async function route() {
  if (timer) { clearInterval(timer); timer = null; }
  const h = new URLSearchParams(location.hash.slice(1)), root = +(h.get("root") || 0);
  try {
    if (h.get("run") && h.get("task")) await showEpisode(root, h.get("run"), h.get("task"), h.get("b"));
    else if (h.get("run")) await showRun(root, h.get("run"));
    else if (h.get("sweep")) await showSweep(root, h.get("sweep"));
    else $("content").innerHTML = `<div class="card">Pick a run or a sweep on the left.</div>`;
  } catch (e) { $("content").innerHTML = `<div class="card error">${esc(e.message)}</div>`; }
  document.body.dataset.ready = location.hash;
}
window.addEventListener("hashchange", route);
loadList().then(route).catch((e) => { $("content").innerHTML = `<div class="card error">${esc(e.message)}</div>`; });
