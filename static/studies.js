// Contour Teach studies: start a grid of runs over parts, watch the progress, see the best choice per
// part and the heatmap, download the rows, and open any run in the viewer as a teaching session.
// An IIFE like programs.js: app.js owns the top-level names; this uses its `api` helper and hook.
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const POLL_MS = 500;
  const TERMINAL = ["done", "failed", "cancelled", "interrupted"];
  let study = null;                        // id of the study on the page
  let timer = null;
  let heatmapAt = -1;                      // rows drawn in the heatmap (redrawn when more arrive)

  const num = (v, d = 3) => (v === null || v === undefined || !Number.isFinite(Number(v)) ? "—" : Number(v).toPrecision(d));
  const el = (tag, props = {}, ...children) => { const n = document.createElement(tag); Object.assign(n, props); n.append(...children); return n; };
  const list = (text, kind) => text.split(",").map((v) => v.trim()).filter((v) => v).map(kind);

  function say(msg) {
    $("study-error").textContent = msg || "";
    $("study-error").hidden = !msg;
  }

  function checked(box) {
    return [...$(box).querySelectorAll("input:checked")].map((i) => i.value);
  }

  function request() {
    const grid = { sdd_mm: list($("study-sdd").value, Number), dx_mm: list($("study-dx").value, Number),
                   seed: list($("study-seed").value, (v) => parseInt(v, 10)), lines: parseInt($("study-lines").value, 10) || 1 };
    return { parts: checked("study-parts"), grid, algorithm: checked("study-algorithms"), metric: $("study-metric").value };
  }

  function showSize() {
    const r = request();
    const runs = r.parts.length * r.grid.sdd_mm.length * r.grid.dx_mm.length * r.grid.seed.length * r.grid.lines * r.algorithm.length;
    $("study-size").textContent = `${runs} runs`;
  }

  async function start(ev) {
    ev.preventDefault();
    say("");
    try {
      const created = await api("POST", "/api/studies", request());
      watch(created.id);
    } catch (e) {
      say(e.message);
    }
  }

  function watch(id) {
    study = id;
    heatmapAt = -1;
    $("study-live").hidden = false;
    $("study-heatmap").hidden = true;
    $("study-csv").href = `/api/studies/${id}/export?format=csv`;
    $("study-parquet").href = `/api/studies/${id}/export?format=parquet`;
    if (timer) clearInterval(timer);
    timer = setInterval(poll, POLL_MS);
    poll();
  }

  async function poll() {
    const id = study;
    let d;
    try {
      d = await api("GET", `/api/studies/${id}`);
    } catch (e) {
      say(e.message);
      clearInterval(timer);
      return;
    }
    if (id !== study) return;
    const p = d.progress;
    $("study-id").textContent = d.id.slice(0, 8);
    $("study-state").textContent = d.state;
    $("study-state").dataset.state = d.state;
    $("study-progress").value = p.total ? p.done / p.total : 0;
    $("study-progress-text").textContent = `${p.done} / ${p.total} runs` +
      (p.rate_per_s ? `, ${p.rate_per_s.toFixed(2)} runs/s` : "") +
      (p.eta_s !== null && p.eta_s !== undefined && d.state === "running" ? `, ${Math.round(p.eta_s)} s to go` : "") +
      (d.error ? ` — ${d.error}` : "");
    $("study-cancel").disabled = d.state !== "running";
    renderBest(d);
    renderRows(d);
    const finished = TERMINAL.includes(d.state);
    // The heatmap when the study ends (and while it runs, every 10 new rows): a PNG drawn by the server.
    if (d.rows.length && (finished ? heatmapAt !== d.rows.length : d.rows.length >= heatmapAt + 10)) {
      heatmapAt = d.rows.length;
      const img = $("study-heatmap");
      img.onload = () => { img.hidden = false; img.dataset.rows = String(heatmapAt); img.dataset.state = d.state; };
      img.src = `/api/studies/${id}/heatmap.png?metric=${encodeURIComponent(d.metric)}&rows=${heatmapAt}`;
    }
    if (finished) clearInterval(timer);
  }

  function renderBest(d) {
    $("study-best").tBodies[0].replaceChildren(...d.best.map((b) => el("tr", {},
      el("td", { textContent: b.part_name }), el("td", { textContent: num(b.sdd_mm) }), el("td", { textContent: num(b.dx_mm) }),
      el("td", { textContent: b.algorithm || "—" }),
      el("td", { textContent: b.value === null ? "—" : `${b.metric} ${num(b.value, 4)}` }),
      el("td", { textContent: String(b.runs) }), el("td", { textContent: String(b.faults) }))));
  }

  function renderRows(d) {
    $("study-row-count").textContent = String(d.rows.length);
    $("study-rows").tBodies[0].replaceChildren(...d.rows.map((r) => {
      const tr = el("tr", { className: r.fault ? "fault" : "", title: "watch this run in the viewer" },
        el("td", { textContent: String(r.run) }), el("td", { textContent: r.part_name }),
        el("td", { textContent: num(r.sdd_mm) }), el("td", { textContent: num(r.dx_mm) }),
        el("td", { textContent: r.algorithm }), el("td", { textContent: String(r.seed) }),
        el("td", { textContent: String(r.n ?? "—") }), el("td", { textContent: num(r.mse_mm2, 4) }),
        el("td", { textContent: String(r.moves ?? "—") }), el("td", { textContent: r.fault || "" }));
      tr.dataset.run = String(r.run);
      tr.onclick = () => openRun(d.id, r.run);
      return tr;
    }));
  }

  async function openRun(id, run) {
    say("");
    try {
      const opened = await api("POST", `/api/studies/${id}/runs/${run}/session`);
      await api("POST", `/api/sessions/${opened.session_id}/start`);
      if (window.contourTeach && window.contourTeach.select) await window.contourTeach.select(opened.session_id);
      document.getElementById("viewer").scrollIntoView({ behavior: "smooth" });
    } catch (e) {
      say(e.message);
    }
  }

  async function cancel() {
    if (!study) return;
    try {
      await api("POST", `/api/studies/${study}/cancel`);
    } catch (e) {
      say(e.message);
    }
    poll();
  }

  function checkbox(box, value, label, on) {
    const input = el("input", { type: "checkbox", value, checked: on });
    input.onchange = showSize;
    $(box).append(el("label", {}, input, label));
  }

  async function init() {
    $("study-form").addEventListener("submit", start);
    $("study-cancel").onclick = cancel;
    for (const id of ["study-sdd", "study-dx", "study-seed", "study-lines"]) $(id).oninput = showSize;
    try {
      const parts = await api("GET", "/api/workpieces");
      parts.forEach((w, i) => checkbox("study-parts", w.id, w.name, i < 2));
      // The engine's algorithms from /api/meta (static/meta.js; one registry); the paper's Table 1 and edge_search ticked.
      const algorithms = (await META.ready).algorithms.map((a) => a.name);
      algorithms.forEach((a) => checkbox("study-algorithms", a, a, a === "dual_sensor" || a === "edge_search"));
      const metrics = ["mse_mm2", "std_mm", "max_abs_mm", "rms_mm", "coverage"];
      $("study-metric").replaceChildren(...metrics.map((m) => el("option", { value: m, textContent: m })));
      showSize();
      const latest = await api("GET", "/api/studies?limit=1");
      if (latest.items.length) watch(latest.items[0].id);
    } catch (e) {
      say(e.message);
    }
    $("studies").dataset.ready = "1";
  }

  init();
})();
