// The login page: POST the name and password, then back to where the user came from (same site only).
"use strict";

const $ = (id) => document.getElementById(id);

function nextPage() {
  const next = new URLSearchParams(location.search).get("next") || "/";
  return next.startsWith("/") && !next.startsWith("//") ? next : "/";  // never off this site
}

function showError(text) {
  $("login-error").textContent = text;
  $("login-error").hidden = !text;
}

async function login(ev) {
  ev.preventDefault();
  showError("");
  let res, data = null;
  try {
    res = await fetch("/api/auth/login", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ name: $("login-name").value, password: $("login-password").value }),
    });
    data = await res.json();
  } catch (e) {
    showError(`The server did not answer (${e.message}).`);
    return;
  }
  if (!res.ok) {
    const detail = data && typeof data.detail === "string" ? data.detail : res.statusText;
    showError(res.status === 429 ? `Too many attempts: ${detail}` : `Not logged in: ${detail}`);
    return;
  }
  location.assign(nextPage());
}

async function init() {
  $("login-form").addEventListener("submit", login);
  try {
    const me = await (await fetch("/api/auth/me")).json();
    if (me.user && me.mode === "accounts") location.assign(nextPage());
    if (me.mode === "local") $("login-local").hidden = false;
  } catch (_) { /* the form still works */ }
  document.body.dataset.loginReady = "1";
}

init();
