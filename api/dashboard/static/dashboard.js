// unimo dashboard: polls the API and redraws. Every number shown comes from /api/v1/stats,
// /api/v1/batches and /api/v1/motions as returned (nothing is recomputed here).
const API = "/api/v1";
const params = new URLSearchParams(location.search);
const REFRESH_MS = Number(params.get("refresh") || 3000);
const charts = {};
const STATE_ORDER = ["pending", "generating", "screening", "extracting", "semantic_gate", "geometric_gate",
  "alignment_gate", "tracking", "accepted", "rejected", "failed", "cancelled"];

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  for (const c of children) node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return node;
}
const pct = (x) => (x === null || x === undefined ? "—" : (100 * x).toFixed(1) + " %");

// Where reads need an API key (UNIMO_REQUIRE_KEYS_FOR_READS), the page asks for one and keeps it for this tab.
let apiKey = sessionStorage.getItem("unimo-api-key") || "";
const authHeaders = () => (apiKey ? { Authorization: `Bearer ${apiKey}` } : {});

function askForKey() {
  document.getElementById("key-form").hidden = false;
  document.getElementById("key-input").focus();
}

document.getElementById("key-form").addEventListener("submit", (event) => {
  event.preventDefault();
  apiKey = document.getElementById("key-input").value.trim();
  sessionStorage.setItem("unimo-api-key", apiKey);
  document.getElementById("key-form").hidden = true;
  refresh();
});

async function getJSON(path) {
  const res = await fetch(API + path, { headers: { Accept: "application/json", ...authHeaders() } });
  if (res.status === 401) {
    askForKey();
    throw new Error("an API key is needed to read");
  }
  if (!res.ok) throw new Error(`${path}: ${res.status}`);
  return res.json();
}

// A download link cannot carry a header: with a key, the file is fetched and handed to the browser.
async function download(event) {
  if (!apiKey) return;
  event.preventDefault();
  const res = await fetch(event.currentTarget.href, { headers: authHeaders() });
  if (res.status === 401) return askForKey();
  window.open(URL.createObjectURL(await res.blob()), "_blank");
}

function drawCards(stats) {
  const box = document.getElementById("state-cards");
  box.replaceChildren(el("div", { class: "card", "data-state": "total" },
    el("div", { class: "n" }, stats.total), el("div", { class: "k" }, "motions")));
  for (const s of STATE_ORDER) {
    box.append(el("div", { class: "card", "data-state": s },
      el("div", { class: `n state-${s}` }, stats.states[s] ?? 0), el("div", { class: "k" }, s.replace("_", " "))));
  }
}

function drawFunnel(stats) {
  const body = document.querySelector("#funnel-table tbody");
  body.replaceChildren(...stats.funnel.map((g) => el("tr", { "data-stage": g.stage },
    el("td", {}, g.stage), el("td", { class: "entered" }, g.entered), el("td", { class: "passed" }, g.passed),
    el("td", { class: "rejected" }, g.rejected), el("td", { class: "failed" }, g.failed),
    el("td", { class: "in-progress" }, g.in_progress), el("td", { class: "pass-rate" }, pct(g.pass_rate)))));
  const note = document.getElementById("imported-note");
  note.hidden = !stats.imported;
  note.textContent = `${stats.imported} motions brought their video (uploads): counted from screening on, not as generated`;
  // How tracking decisions started: the universal policy as it is, fine-tuned from it, or trained from scratch.
  const paths = document.getElementById("paths-table");
  const names = { zero_shot: "zero-shot (universal policy)", fine_tune: "fine-tuned from universal", scratch: "from scratch",
    infeasible: "pre-check (infeasible, no policy)" };
  paths.hidden = Object.keys(stats.tracking_paths).length === 0;
  const order = Object.keys(names);
  const rank = (path) => (order.includes(path) ? order.indexOf(path) : order.length);
  const entries = Object.entries(stats.tracking_paths).sort(([a], [b]) => rank(a) - rank(b));
  paths.tBodies[0].replaceChildren(...entries.map(([path, n]) => el("tr", { "data-path": path },
    el("td", {}, names[path] ?? path), el("td", { class: "accepted" }, n.accepted), el("td", { class: "rejected" }, n.rejected))));
  const data = {
    labels: stats.funnel.map((g) => g.stage),
    datasets: [
      { label: "passed", data: stats.funnel.map((g) => g.passed), backgroundColor: "#4cc38a" },
      { label: "rejected", data: stats.funnel.map((g) => g.rejected), backgroundColor: "#e5645a" },
      { label: "failed", data: stats.funnel.map((g) => g.failed), backgroundColor: "#e6b450" },
      { label: "in progress", data: stats.funnel.map((g) => g.in_progress), backgroundColor: "#6ea8fe" },
    ],
  };
  if (!charts.funnel) {
    charts.funnel = new Chart(document.getElementById("funnel-chart"), {
      type: "bar", data,
      options: { animation: false, responsive: true, scales: { x: { stacked: true }, y: { stacked: true, beginAtZero: true } },
        plugins: { legend: { labels: { color: "#d8dee6" } } } },
    });
  } else { charts.funnel.data = data; charts.funnel.update(); }

  const reasons = document.querySelector("#reasons-table tbody");
  const rows = [];
  for (const [stage, kinds] of Object.entries(stats.rejection_reasons)) {
    for (const [kind, n] of Object.entries(kinds)) rows.push(el("tr", {}, el("td", {}, stage), el("td", {}, kind), el("td", {}, n)));
  }
  reasons.replaceChildren(...rows);
}

function drawDistributions(stats) {
  const box = document.getElementById("distributions");
  const entries = [];
  for (const [stage, metrics] of Object.entries(stats.distributions)) {
    for (const [name, h] of Object.entries(metrics)) if (h.count > 0) entries.push([`${stage}.${name}`, h]);
  }
  document.getElementById("no-distributions").hidden = entries.length > 0;
  for (const [key, h] of entries) {
    const labels = h.counts.map((_, i) => ((h.edges[i] + h.edges[i + 1]) / 2).toPrecision(3));
    const data = { labels, datasets: [{ label: `${key} (n=${h.count}, median ${h.p50.toPrecision(3)})`, data: h.counts,
      backgroundColor: "#6ea8fe" }] };
    if (!charts[key]) {
      const canvas = el("canvas", { "data-metric": key, height: "150" });
      box.append(el("div", {}, canvas));
      charts[key] = new Chart(canvas, { type: "bar", data, options: { animation: false,
        plugins: { legend: { labels: { color: "#d8dee6" } } }, scales: { y: { beginAtZero: true } } } });
    } else { charts[key].data = data; charts[key].update(); }
  }
}

function drawBatches(page) {
  const body = document.querySelector("#batches-table tbody");
  body.replaceChildren(...page.items.map((b) => {
    const share = b.motions ? b.finished / b.motions : 0;
    return el("tr", { "data-batch": b.id }, el("td", {}, b.id), el("td", {}, b.name || "—"),
      el("td", {}, el("span", { class: "bar" }, el("span", { style: `width:${(100 * share).toFixed(0)}%` })),
        ` ${b.finished}/${b.motions}`),
      el("td", { class: "state-accepted" }, b.counts.accepted), el("td", { class: "state-rejected" }, b.counts.rejected),
      el("td", { class: "state-failed" }, b.counts.failed), el("td", {}, new Date(b.created_at).toLocaleString()));
  }));
  const select = document.getElementById("batch-filter");
  const known = new Set([...select.options].map((o) => o.value));
  for (const b of page.items) if (!known.has(String(b.id))) select.append(el("option", { value: b.id }, `#${b.id} ${b.name}`));
}

function drawMotions(page) {
  const body = document.querySelector("#motions-table tbody");
  body.replaceChildren(...page.items.map((m) => el("tr", { "data-motion": m.id },
    el("td", {}, m.id), el("td", { class: "prompt" }, m.prompt), el("td", { class: `state-${m.state}` }, m.state),
    el("td", { class: "prompt" }, m.reason || ""),
    el("td", {}, m.video ? videoLink(m.video) : "—"))));
}

function videoLink(href) {
  const link = el("a", { href, target: "_blank" }, "video");
  link.addEventListener("click", download);
  return link;
}

async function refresh() {
  const batch = document.getElementById("batch-filter").value;
  const q = batch ? `?batch_id=${batch}` : "";
  try {
    const [stats, batches, motions, health] = await Promise.all([
      getJSON(`/stats${q}`), getJSON("/batches?limit=20"), getJSON(`/motions${q ? q + "&" : "?"}limit=25`),
      getJSON("/health").catch(() => ({ status: "unavailable" })),
    ]);
    drawCards(stats); drawFunnel(stats); drawDistributions(stats); drawBatches(batches); drawMotions(motions);
    const pill = document.getElementById("health");
    pill.textContent = health.status; pill.className = `pill ${health.status === "ok" ? "ok" : "bad"}`;
    document.getElementById("updated").textContent = `updated ${new Date().toLocaleTimeString()}`;
    document.body.dataset.loaded = "true";
  } catch (err) {
    document.getElementById("health").textContent = String(err);
  }
}

document.getElementById("batch-filter").addEventListener("change", refresh);
refresh();
setInterval(refresh, REFRESH_MS);
