// Shared by every page of the dashboard: the API client (with ETags), DOM
// helpers that only ever set text (never HTML from data), and formatting.
"use strict";

const clp = (() => {
  const etags = new Map();  // path -> {etag, body}

  // GET an API path; a 304 answers from what the last 200 said. A 401 sends
  // the page to the login form; other errors throw with the API's message.
  async function api(path) {
    const headers = {};
    const known = etags.get(path);
    if (known) headers["If-None-Match"] = known.etag;
    const response = await fetch(path, {headers, credentials: "same-origin", cache: "no-store"});
    if (response.status === 304 && known) return {body: known.body, changed: false};
    if (response.status === 401) {
      window.location.assign("/login");
      throw new Error("not signed in");
    }
    const body = await response.json();
    if (!response.ok) {
      const e = body && body.error ? body.error : {code: String(response.status), message: ""};
      throw new Error(e.code + ": " + e.message);
    }
    const etag = response.headers.get("ETag");
    if (etag) etags.set(path, {etag, body});
    return {body, changed: true};
  }

  // An element with attributes and children; strings become text nodes.
  function el(tag, attrs, ...children) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === undefined || v === null) continue;
      if (k === "class") node.className = v;
      else if (k === "text") node.textContent = v;
      else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
      else if (k === "dataset") Object.assign(node.dataset, v);
      else node.setAttribute(k, v);
    }
    for (const c of children) {
      if (c === null || c === undefined) continue;
      node.appendChild(typeof c === "string" || typeof c === "number"
                           ? document.createTextNode(String(c)) : c);
    }
    return node;
  }

  function clear(node) {
    while (node.firstChild) node.removeChild(node.firstChild);
    return node;
  }

  // A proto3 JSON number (64-bit integers come as strings, NaN as "NaN").
  function num(v) {
    if (v === null || v === undefined || v === "") return null;
    const n = Number(v);
    return Number.isNaN(n) ? null : n;
  }

  function fmt(v, digits) {
    const n = num(v);
    if (n === null) return "–";
    if (Number.isInteger(n) && Math.abs(n) < 1e12) return String(n);
    const a = Math.abs(n);
    if (a !== 0 && (a < 1e-3 || a >= 1e6)) return n.toExponential(digits || 3);
    return n.toPrecision(digits || 4).replace(/\.?0+$/, "");
  }

  function duration(s) {
    const n = num(s);
    if (n === null) return "–";
    if (n < 60) return n.toFixed(0) + " s";
    if (n < 3600) return (n / 60).toFixed(1) + " min";
    return (n / 3600).toFixed(1) + " h";
  }

  function shortState(state) {
    return String(state || "").replace(/^SWEEP_STATE_/, "").replace(/^POINT_STATUS_/, "");
  }

  function param(name) {
    return new URLSearchParams(window.location.search).get(name);
  }

  // Calls fn now and then every ms milliseconds (after each call ends).
  function every(ms, fn) {
    let stopped = false;
    const tick = async () => {
      if (stopped) return;
      try {
        await fn();
        showError("");
      } catch (e) {
        showError(e.message);
      }
      if (!stopped) setTimeout(tick, ms);
    };
    tick();
    return () => { stopped = true; };
  }

  function showError(message) {
    const box = document.getElementById("error");
    if (box) {
      box.textContent = message;
      box.hidden = !message;
    }
  }

  function header(title) {
    const nav = document.getElementById("nav");
    if (!nav) return;
    clear(nav).append(
        el("a", {href: "/"}, "Sweeps"), el("a", {href: "/workers"}, "Workers"),
        el("button", {type: "button", class: "link", onclick: async () => {
          await fetch("/api/v1/logout", {method: "POST", credentials: "same-origin"});
          window.location.assign("/login");
        }}, "Sign out"));
    if (title) document.title = title + " · clpsweep";
  }

  function download(name, text, type) {
    const url = URL.createObjectURL(new Blob([text], {type}));
    const a = el("a", {href: url, download: name});
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 1000);
  }

  // Colours of a perceptual ramp (viridis, 9 stops), t in [0, 1].
  const ramp = ["#440154", "#472d7b", "#3b528b", "#2c728e", "#21918c", "#28ae80", "#5ec962",
                "#addc30", "#fde725"];
  const rampRgb = ramp.map((c) => [1, 3, 5].map((i) => parseInt(c.slice(i, i + 2), 16)));
  // [r, g, b], interpolated between the stops.
  function colour(t) {
    const x = Math.max(0, Math.min(1, t)) * (ramp.length - 1);
    const i = Math.min(ramp.length - 2, Math.floor(x)), f = x - i;
    return rampRgb[i].map((c, k) => Math.round(c + f * (rampRgb[i + 1][k] - c)));
  }
  const palette = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
                   "#17becf", "#7f7f7f", "#bcbd22"];

  return {api, el, clear, num, fmt, duration, shortState, param, every, showError, header,
          download, colour, palette};
})();
