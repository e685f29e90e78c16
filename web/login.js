// The sign-in form: the client token, posted as JSON, sets the session cookie.
"use strict";

document.getElementById("login").addEventListener("submit", async (event) => {
  event.preventDefault();
  const token = document.getElementById("token").value.trim();
  const message = document.getElementById("message");
  message.textContent = "";
  const response = await fetch("/api/v1/login", {
    method: "POST", credentials: "same-origin",
    headers: {"Content-Type": "application/json"}, body: JSON.stringify({token})});
  if (response.ok) {
    window.location.assign("/");
    return;
  }
  const body = await response.json().catch(() => ({}));
  message.textContent = body.error ? body.error.message : "sign-in failed";
});
