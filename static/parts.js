// Contour Teach parts: upload (with progress), the list of parts, placing or turning a part (and the warnings' one-click offers), preview in the viewer, and the line picked by two clicks.
"use strict";

let pickWanted = 0;      // clicks still to take from the viewer (2 = start, 1 = end)
let pickAfter = 0;       // newest pick already used
let pickTimer = null;
let previewTimer = null;
let placeAsked = 0;      // the newest request for the placing form's figures
let placeEdited = false; // the user changed a placing field since that request went out
const PLACE_FIELDS = ["place-units", "place-up_axis", "place-x_mm", "place-y_mm", "place-yaw_deg"];

// --- the list -----------------------------------------------------------------------------------

async function loadParts(selectId) {
  workpieces = await api("GET", "/api/workpieces");
  const sel = $("workpiece_id");
  const keep = selectId || sel.value;
  sel.replaceChildren(...workpieces.map((w) => {
    const o = document.createElement("option");
    o.value = w.id;
    o.textContent = w.kind === "upload" ? `${w.name} (uploaded)` : w.name;
    return o;
  }));
  if (workpieces.some((w) => w.id === keep)) sel.value = keep;
  renderParts();
  updatePlaceholders();
}

function size(w) {
  const [lo, hi] = w.bounds_mm;
  return `${(hi[0] - lo[0]).toFixed(0)}×${(hi[1] - lo[1]).toFixed(0)}×${(hi[2] - lo[2]).toFixed(0)} mm`;
}

function renderParts() {
  const chosen = $("workpiece_id").value;
  $("part-list").querySelector("tbody").replaceChildren(...workpieces.map((w) => {
    const tr = document.createElement("tr");
    tr.dataset.id = w.id;
    if (w.id === chosen) tr.className = "current";
    const name = document.createElement("td");
    name.textContent = w.name;
    name.title = w.id;
    const dims = document.createElement("td");
    dims.textContent = size(w);
    dims.className = "dims";
    const act = document.createElement("td");
    const use = document.createElement("button");
    use.type = "button";
    use.textContent = "teach on";
    use.className = "choose";
    use.onclick = () => choose(w.id);
    act.append(use);
    if (w.kind === "upload") {
      const del = document.createElement("button");
      del.type = "button";
      del.textContent = "delete";
      del.className = "delete";
      del.onclick = () => removePart(w);
      act.append(" ", del);
    }
    tr.append(name, dims, act);
    return tr;
  }));
}

async function choose(id) {
  $("workpiece_id").value = id;
  onPartChanged();
}

function onPartChanged() {
  const w = workpieces.find((p) => p.id === $("workpiece_id").value);
  // A new part: its own line (empty start/end/yaw) and its own length, a built-in's too (else an
  // upload's length would stay in the form and cut the built-in's line short).
  ["start_x_mm", "start_y_mm", "end_x_mm", "end_y_mm", "yaw_deg"].forEach((id) => { $(id).value = ""; });
  if (w) $("length_mm").value = w.length_mm.toFixed(1);
  renderParts();
  updatePlaceholders();
  preview();
  showPlacing(w);
}

// --- placing a stored upload again (units, up axis, centre, turn) -----------------------------------

async function showPlacing(w) {
  const box = $("place-box");
  if (!w || w.kind !== "upload") {
    box.hidden = true;
    renderOffers(null);
    return;
  }
  const asked = ++placeAsked;
  placeEdited = false;
  try {
    const d = await api("GET", `/api/workpieces/${w.id}`);
    // A late answer neither undoes what the user typed meanwhile nor overrides a newer answer.
    if (asked === placeAsked) fillPlacing(d, placeEdited);
  } catch (e) {
    showError(e.message);
  }
}

function fillPlacing(d, keepFields) {
  if (d.id !== $("workpiece_id").value) return;
  $("place-box").hidden = false;
  if (!keepFields) {
    $("place-units").value = d.units;
    $("place-up_axis").value = d.up_axis;
    $("place-x_mm").value = d.placement.x_mm;
    $("place-y_mm").value = d.placement.y_mm;
    $("place-yaw_deg").value = d.placement.yaw_deg;
  }
  const [lo, hi] = d.bounds_mm;
  const warn = d.warnings.length ? ` Warnings: ${d.warnings.join("; ")}.` : "";
  $("place-status").textContent = `${d.name}: ${size(d)} as placed (${d.units}, ${d.up_axis} up), top at ` +
    `${hi[2].toFixed(1)} mm.${warn}`;
  renderOffers(d);
}

// One button per change the part's warnings suggest (read it in inches, lay it flat, move it into reach).
function renderOffers(d) {
  const box = $("upload-offers");
  box.replaceChildren(...(d ? d.offers : []).map((o) => {
    const b = document.createElement("button");
    b.type = "button";
    b.textContent = o.label;
    b.dataset.change = JSON.stringify(o.change);
    b.onclick = () => placeAgain(d.id, o.change);
    return b;
  }));
}

async function placeAgain(id, change) {
  showError("");
  try {
    const d = await api("PATCH", `/api/workpieces/${id}`, change);
    await loadParts(id);
    onPartChanged();
    $("upload-status").textContent = `Placed ${d.name} again: ${size(d)}.`;
  } catch (e) {
    showError(e.message);
  }
}

function placeFromForm() {
  const change = { units: $("place-units").value, up_axis: $("place-up_axis").value };
  for (const f of ["x_mm", "y_mm", "yaw_deg"]) {
    const v = $(`place-${f}`).value;
    if (v !== "") change[f] = Number(v);
  }
  placeAgain($("workpiece_id").value, change);
}

async function removePart(w) {
  showError("");
  try {
    const out = await api("DELETE", `/api/workpieces/${w.id}`);
    const kept = out.programs_kept ? ` ${out.programs_kept} program(s) taught on it are kept.` : "";
    $("upload-status").textContent = `Deleted ${out.name}.${kept}`;
    const wasChosen = $("workpiece_id").value === w.id;
    await loadParts(wasChosen ? "semicircle" : undefined);
    if (wasChosen) onPartChanged();
  } catch (e) {
    showError(e.message);
  }
}

// --- preview ------------------------------------------------------------------------------------

function point(xId, yId) {
  const x = $(xId).value, y = $(yId).value;
  if (x === "" || y === "" || !Number.isFinite(Number(x)) || !Number.isFinite(Number(y))) return undefined;
  return [Number(x), Number(y)];
}

async function preview() {
  const id = $("workpiece_id").value;
  if (!id) return;
  const body = {};
  const start = point("start_x_mm", "start_y_mm"), end = point("end_x_mm", "end_y_mm");
  if (start) body.start_mm = start;
  if (end) body.end_mm = end;
  try {
    await api("POST", `/api/workpieces/${id}/preview${viewQuery()}`, body); // this page's view only
  } catch (e) {
    showError(e.message);
  }
}

function previewSoon() {
  clearTimeout(previewTimer);
  previewTimer = setTimeout(preview, 300);
}

// --- upload -------------------------------------------------------------------------------------

function upload() {
  showError("");
  const file = $("upload-file").files[0];
  if (!file) {
    showError(`Upload: choose a mesh file first (${META.data.upload.file_types.join(", ").toUpperCase()}).`);
    return;
  }
  const form = new FormData();
  form.append("file", file, file.name);
  const name = $("upload-name").value.trim();
  if (name) form.append("name", name);
  form.append("units", $("upload-units").value);
  form.append("up_axis", $("upload-up_axis").value);
  ["x_mm", "y_mm", "yaw_deg"].forEach((f) => form.append(f, $(`upload-${f}`).value));
  const bar = $("upload-progress"), status = $("upload-status");
  bar.hidden = false;
  bar.value = 0;
  status.textContent = `Uploading ${file.name} (${(file.size / 1e6).toFixed(1)} MB)…`;
  $("btn-upload").disabled = true;
  renderOffers(null);
  // XMLHttpRequest, not fetch: only it reports upload progress.
  const xhr = new XMLHttpRequest();
  xhr.open("POST", "/api/workpieces");
  for (const [name, value] of Object.entries(csrfHeaders())) xhr.setRequestHeader(name, value);  // auth.js
  xhr.upload.onprogress = (e) => { if (e.lengthComputable) bar.value = e.loaded / e.total; };
  xhr.upload.onload = () => { status.textContent = "Checking the mesh…"; };
  xhr.onerror = () => {
    $("btn-upload").disabled = false;
    bar.hidden = true;
    status.textContent = "";
    showError("Upload: the server did not answer. Is contour-teach serve running?");
  };
  xhr.onload = async () => {
    $("btn-upload").disabled = false;
    bar.value = 1;
    let data = null;
    try { data = JSON.parse(xhr.responseText); } catch (_) { /* not JSON */ }
    if (xhr.status !== 201) {
      bar.hidden = true;
      status.textContent = "";
      const detail = data && typeof data.detail === "string" ? data.detail : xhr.statusText;
      showError(`Upload refused — ${describeStatus(xhr.status)}: ${detail}`);
      if (data && data.suggested_units) offerRetry(data);
      return;
    }
    const warn = data.warnings && data.warnings.length ? ` Warnings: ${data.warnings.join("; ")}.` : "";
    // Said once the part is listed and chosen (as placing again does): never beside the previous part.
    try {
      await loadParts(data.id);
      onPartChanged();
    } catch (e) {
      showError(e.message);
    }
    status.textContent = `Uploaded ${data.name}: ${data.faces.toLocaleString()} faces.${warn}`;
  };
  xhr.send(form);
}

// A size refused in the units given but fine in others: send the same file again in those, one click.
function offerRetry(data) {
  const b = document.createElement("button");
  b.type = "button";
  const dims = data.suggested_extents_mm.map((v) => Number(v.toPrecision(4))).join(" × ");
  b.textContent = `Upload it again in ${data.suggested_units} (${dims} mm)`;
  b.onclick = () => {
    $("upload-units").value = data.suggested_units;
    upload();
  };
  $("upload-offers").replaceChildren(b);
}

// --- picking the line in the viewer -------------------------------------------------------------

async function startPicking() {
  showError("");
  try {
    pickAfter = (await api("GET", `/api/viewer/picks?after=0${viewQuery("&")}`)).last;
  } catch (e) {
    showError(e.message);
    return;
  }
  pickWanted = 2;
  await preview();
  $("pick-status").textContent = "Click the start point on the part in the viewer…";
  $("btn-pick").disabled = true;
  clearInterval(pickTimer);
  pickTimer = setInterval(pollPicks, 250);
}

let pickPolling = false;

async function pollPicks() {
  // One poll at a time: two in flight would both hand out the same click (start = end).
  if (pickPolling) return;
  pickPolling = true;
  let got;
  try {
    got = await api("GET", `/api/viewer/picks?after=${pickAfter}${viewQuery("&")}`);
  } catch (e) {
    return; // the next poll tries again
  } finally {
    pickPolling = false;
  }
  if (pickWanted === 0) return;
  const mine = got.items.filter((p) => p.workpiece_id === $("workpiece_id").value);
  pickAfter = got.last;
  for (const p of mine) {
    if (pickWanted === 2) {
      $("start_x_mm").value = p.x_mm.toFixed(1);
      $("start_y_mm").value = p.y_mm.toFixed(1);
      $("end_x_mm").value = "";
      $("end_y_mm").value = "";
      pickWanted = 1;
      $("pick-status").textContent = "…now click the end point.";
    } else if (pickWanted === 1) {
      $("end_x_mm").value = p.x_mm.toFixed(1);
      $("end_y_mm").value = p.y_mm.toFixed(1);
      $("yaw_deg").value = "";
      pickWanted = 0;
    }
  }
  if (pickWanted === 0) {
    clearInterval(pickTimer);
    pickTimer = null;
    $("btn-pick").disabled = false;
    $("pick-status").textContent = "Line picked: start → end (yaw and length follow from them).";
    preview();
  }
}

function initParts() {
  $("btn-upload").onclick = upload;
  $("btn-place").onclick = placeFromForm;
  PLACE_FIELDS.forEach((id) => ["input", "change"].forEach((ev) => $(id).addEventListener(ev, () => { placeEdited = true; })));
  $("btn-pick").onclick = startPicking;
  $("workpiece_id").addEventListener("change", onPartChanged);
  ["start_x_mm", "start_y_mm", "end_x_mm", "end_y_mm"].forEach((id) => $(id).addEventListener("input", previewSoon));
  // app.js fills the select at start; the list and the kinds come from here once it has.
  const wait = setInterval(() => {
    if (document.body.dataset.ready !== "1") return;
    clearInterval(wait);
    // the unit and up-axis selects are filled by static/meta.js, before app.js marks the page ready
    loadParts().then(() => { document.body.dataset.parts = "1"; }).catch((e) => showError(e.message));
  }, 50);
}

initParts();
