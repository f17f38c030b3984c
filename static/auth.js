// Who is using the page: local mode (no accounts) or a logged-in user; the CSRF token every change sends.
"use strict";

const auth = { me: null };

// Headers a state-changing request carries: the login's CSRF token (none in local mode).
function csrfHeaders() {
  return auth.me && auth.me.csrf_token ? { "X-CSRF-Token": auth.me.csrf_token } : {};
}

function toLogin() {
  const next = location.pathname + location.search;
  location.assign(`/login.html?next=${encodeURIComponent(next)}`);
}

async function logout() {
  await fetch("/api/auth/logout", { method: "POST", headers: csrfHeaders() });
  toLogin();
}

// Resolved once the page knows who it is for; app.js waits for it before its first API call.
const authReady = (async () => {
  const who = document.getElementById("who");
  const banner = document.getElementById("mode-banner");
  let me;
  try {
    const res = await fetch("/api/auth/me");
    me = await res.json();
  } catch (e) {
    if (who) who.textContent = "server unreachable";
    return null;
  }
  auth.me = me;
  if (me.login_required && !me.user) {
    toLogin();
    return new Promise(() => {});  // the page is leaving: nothing else should run
  }
  document.body.dataset.role = me.role || "";
  if (me.mode === "local") {
    if (banner) {
      banner.hidden = false;
      banner.textContent = "Local mode: no accounts, no login — anyone on this computer can use this page. " +
        "`contour-teach user add NAME --role admin` turns login on.";
    }
    if (who) who.textContent = "local mode";
  } else if (who) {
    who.textContent = `${me.user} (${me.role}) `;
    const out = document.createElement("button");
    out.type = "button";
    out.id = "btn-logout";
    out.textContent = "Log out";
    out.onclick = logout;
    who.append(out);
  }
  return me;
})();
