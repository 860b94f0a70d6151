// tpdg playground: solves theta through the service's own API (POST /solve) and draws the
// answer. No build step and no external URL: uPlot is vendored and served by the service.
"use strict";

const PRESETS = {
  nominal: { engine_angle_deg: 10, glideslope_deg: 80, pointing_deg: 60, r0: [2000, 2000, 1000], v0: [-15, -15, -30] },
  scp: { engine_angle_deg: 27, glideslope_deg: 86, pointing_deg: 40, r0: [2000, 0, 1500], v0: [80, 30, -75] },
  unreachable: { engine_angle_deg: 10, glideslope_deg: 80, pointing_deg: 60, r0: [100, 100, 300], v0: [0, 0, -130] },
};

// The paper's sampler (problem.md): one of three boxes around the nominal theta, then each
// component uniform in it (full widths: angle deg / position m / velocity m/s).
const BOXES = [[20, 500, 200], [20, 1000, 100], [10, 100, 10]];

// Constraint families in catalogue (strategy) order, with their entry counts for N nodes.
const FAMILIES = [
  ["velocity", (n) => n], ["glideslope", (n) => n], ["thrust_lower", (n) => n - 1],
  ["thrust_upper", (n) => n - 1], ["thrust_norm", (n) => n - 1], ["mass_lower", (n) => n],
  ["mass_upper", (n) => n], ["pointing", (n) => n - 1], ["dry_mass", () => 1],
];

const $ = (id) => document.getElementById(id);
const plots = {};
let vehicle = null;
let solveCount = 0;

function randomDraw() {
  const [a, p, v] = BOXES[Math.floor(Math.random() * BOXES.length)];
  const c = PRESETS.nominal;
  const around = (x, w) => x + w * (Math.random() - 0.5);
  const clamp = (x, lo, hi) => Math.min(hi, Math.max(lo, x));
  const r = (x) => Math.round(x * 100) / 100;
  return {
    engine_angle_deg: r(clamp(around(c.engine_angle_deg, a), 0, 89.999)),
    glideslope_deg: r(clamp(around(c.glideslope_deg, a), 1e-3, 90)),
    pointing_deg: r(clamp(around(c.pointing_deg, a), 1e-3, 90)),
    r0: c.r0.map((x) => r(around(x, p))),
    v0: c.v0.map((x) => r(around(x, v))),
  };
}

function fillForm(theta, m0) {
  for (const k of ["engine_angle_deg", "glideslope_deg", "pointing_deg"]) $(k).value = theta[k];
  for (let i = 0; i < 3; i++) {
    $("r0_" + i).value = theta.r0[i];
    $("v0_" + i).value = theta.v0[i];
  }
  $("m0_kg").value = m0 == null ? "" : m0;
}

// The form as a request body. Inputs are sent as typed: an empty field is sent as null, and the
// service names it in its error (the page does not validate on its own).
function readForm() {
  const num = (id) => ($(id).value.trim() === "" ? null : Number($(id).value));
  const theta = {
    engine_angle_deg: num("engine_angle_deg"),
    glideslope_deg: num("glideslope_deg"),
    pointing_deg: num("pointing_deg"),
    r0: [0, 1, 2].map((i) => num("r0_" + i)),
    v0: [0, 1, 2].map((i) => num("v0_" + i)),
  };
  const m0 = num("m0_kg");
  return { theta, m0_kg: m0 };
}

function clearErrors() {
  document.querySelectorAll(".err").forEach((e) => { e.textContent = ""; });
  document.querySelectorAll("input.bad").forEach((e) => e.classList.remove("bad"));
}

// Shows an API error next to the field it names (`theta.r0[1]` -> the r0 row, y input).
function showError(err) {
  const field = err.field || "";
  const m = field.match(/^(?:theta\.)?([a-z0-9_]+)(?:\[(\d)\])?/);
  const name = m ? m[1] : "";
  const slot = document.querySelector(`.err[data-for="${name}"]`) || $("form-error");
  slot.textContent = `${err.code}: ${err.message}`;
  const input = m && m[2] !== undefined ? $(`${name}_${m[2]}`) : $(name);
  if (input) input.classList.add("bad");
  else if (name === "r0" || name === "v0") [0, 1, 2].forEach((i) => $(`${name}_${i}`).classList.add("bad"));
}

async function post(body) {
  const resp = await fetch("/solve", {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  return { status: resp.status, body: await resp.json() };
}

const fmt = (x, d) => (typeof x === "number" ? x.toFixed(d) : "");

function fillColumn(prefix, a) {
  const t = a.timings_ms || {};
  $(prefix + "-status").textContent = a.status || "";
  $(prefix + "-path").textContent = a.path || "";
  $(prefix === "tpdg" ? "tpdg-tf" : "full-tf").textContent = fmt(a.tf_s, 3);
  $(prefix === "tpdg" ? "fuel" : "full-fuel").textContent = fmt(a.fuel_kg, 1);
  $(prefix + "-solves").textContent = a.solves == null ? "" : String(a.solves);
  for (const k of ["predict", "reduced_solve", "guard", "repair", "fallback", "total"]) {
    $(`${prefix}-${k}`).textContent = fmt(t[k], 3);
  }
}

function setStatus(state, text) {
  $("status").dataset.state = state;
  $("status").textContent = text;
}

async function solve(mode) {
  clearErrors();
  const body = readForm();
  const req = { theta: body.theta, mode, include_trajectory: true };
  if (body.m0_kg != null) req.m0_kg = body.m0_kg;
  setStatus("busy", mode === "full" ? "Running the full search..." : "Solving...");
  let out;
  try {
    out = await post(req);
  } catch (e) {
    setStatus("error", `request failed: ${e}`);
    return;
  }
  if (out.status !== 200) {
    showError(out.body.error || { code: String(out.status), message: "no error body" });
    setStatus("error", `HTTP ${out.status}`);
    return;
  }
  const a = out.body;
  if (mode === "full") {
    fillColumn("full", a);
    setStatus("done", `full search: ${a.status}`);
    return;
  }
  solveCount += 1;
  fillColumn("tpdg", a);
  for (const id of ["full-status", "full-path", "full-tf", "full-fuel", "full-solves"]) $(id).textContent = "";
  $("reason").textContent = a.reason || "";
  const q = new URLSearchParams({ theta: JSON.stringify(body.theta) });
  if (body.m0_kg != null) q.set("m0_kg", String(body.m0_kg));
  history.replaceState(null, "", "?" + q.toString());
  // A target out of reach: draw the divert to the closest safe landing instead.
  draw(a.divert ? { ...a.divert, strategy: {} } : a, body.theta);
  document.body.dataset.solves = String(solveCount);
  setStatus("done", a.status === "optimal"
    ? `optimal on the ${a.path} path in ${fmt(a.timings_ms.total, 2)} ms`
    : a.divert
      ? `target out of reach: divert to the closest safe landing, ${fmt(a.divert.miss_m, 1)} m away (${fmt(a.timings_ms.total, 1)} ms)`
      : `${a.status}: ${a.reason || ""}`);
}

// ---- drawing ---------------------------------------------------------------------------

function svgEl(name, attrs) {
  const e = document.createElementNS("http://www.w3.org/2000/svg", name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  return e;
}

// An x-y line plot in an SVG (uPlot needs x to grow monotonically; a ground track does not).
function xyPlot(svg, series, opts) {
  svg.replaceChildren();
  const W = 420, H = 320, L = 56, R = 12, T = 10, B = 34;
  const xs = series.flatMap((s) => s.x), ys = series.flatMap((s) => s.y);
  let [x0, x1] = [Math.min(...xs), Math.max(...xs)];
  let [y0, y1] = [Math.min(...ys), Math.max(...ys)];
  if (opts.equal) {
    const span = Math.max(x1 - x0, y1 - y0, 1);
    x1 = x0 + span; y1 = y0 + span * (H - T - B) / (W - L - R);
  }
  const padx = (x1 - x0) * 0.05 || 1, pady = (y1 - y0) * 0.05 || 1;
  x0 -= padx; x1 += padx; y0 -= pady; y1 += pady;
  const sx = (x) => L + (x - x0) / (x1 - x0) * (W - L - R);
  const sy = (y) => H - B - (y - y0) / (y1 - y0) * (H - T - B);
  if (opts.shade) svg.appendChild(svgEl("path", { d: opts.shade(sx, sy, x0, x1, y0, y1), class: "shade" }));
  svg.appendChild(svgEl("rect", { x: L, y: T, width: W - L - R, height: H - T - B, class: "frame" }));
  for (const [v, horiz] of [[x0, true], [x1, true], [y0, false], [y1, false]]) {
    const t = svgEl("text", horiz
      ? { x: sx(v), y: H - B + 14, "text-anchor": v === x0 ? "start" : "end" }
      : { x: L - 4, y: sy(v) + 4, "text-anchor": "end" });
    t.textContent = Math.round(v);
    svg.appendChild(t);
  }
  const xl = svgEl("text", { x: (L + W - R) / 2, y: H - 4, "text-anchor": "middle" });
  xl.textContent = opts.xlabel;
  svg.appendChild(xl);
  for (const s of series) {
    const d = s.x.map((x, i) => `${i ? "L" : "M"}${sx(x).toFixed(1)},${sy(s.y[i]).toFixed(1)}`).join("");
    svg.appendChild(svgEl("path", { d, class: s.cls }));
  }
}

function timePlot(id, title, t, series) {
  const host = $(id);
  const data = [t, ...series.map((s) => s.y)];
  const opts = {
    width: Math.max(300, host.clientWidth || 420),
    height: 220,
    legend: { show: true },
    scales: { x: { time: false } },
    axes: [{ label: "t, s" }, { label: title, size: 60 }],
    series: [{ label: "t, s" }, ...series.map((s) => ({ label: s.label, stroke: s.color, width: s.width || 2, dash: s.dash }))],
  };
  if (plots[id]) plots[id].destroy();
  host.replaceChildren();
  plots[id] = new uPlot(opts, data, host);
}

function draw(a, theta) {
  const tr = a.trajectory;
  if (!tr) {
    for (const id of ["plot-ground", "plot-side", "plot-tight"]) $(id).replaceChildren();
    for (const id of Object.keys(plots)) { plots[id].destroy(); delete plots[id]; $(id).replaceChildren(); }
    return;
  }
  const n = tr.t_s.length;
  const deg = Math.PI / 180;
  const cot = 1 / Math.tan(theta.glideslope_deg * deg);
  const x = tr.r_m.map((r) => r[0]), y = tr.r_m.map((r) => r[1]), z = tr.r_m.map((r) => r[2]);
  const horiz = tr.r_m.map((r) => Math.hypot(r[0], r[1]));
  xyPlot($("plot-ground"), [{ x, y, cls: "traj" }, { x: [0], y: [0], cls: "target" }], { xlabel: "x, m (y up)", equal: true });
  // Side view: the pyramid's floor along the flown direction is z = max(|x|, |y|) cot(gs); its
  // lowest edge over all directions, z = |xy| cot(gs) / sqrt(2), is shaded as the limit.
  xyPlot($("plot-side"), [{ x: horiz, y: z, cls: "traj" }], {
    xlabel: "horizontal distance to the target, m",
    shade: (sx, sy, x0, x1, y0) => {
      const k = cot / Math.SQRT2;
      return `M${sx(0)},${sy(0)}L${sx(x1)},${sy(x1 * k)}L${sx(x1)},${sy(y0)}L${sx(0)},${sy(y0)}Z`;
    },
  });
  const tk = tr.t_s.slice(0, n - 1);
  const thrust = tr.thrust_n.map((f) => Math.hypot(f[0], f[1], f[2]));
  const tilt = tr.thrust_n.map((f) => Math.acos(f[2] / Math.hypot(f[0], f[1], f[2])) / deg);
  const cos = Math.cos(theta.engine_angle_deg * deg);
  const tmax = vehicle.engines * vehicle.thrust_per_engine_n * cos;
  timePlot("plot-thrust", "N", tk, [
    { label: "|T|", y: thrust, color: "#1f5fbf" },
    { label: "rho_min", y: tk.map(() => vehicle.throttle_min * tmax), color: "#b33", dash: [6, 4], width: 1 },
    { label: "rho_max", y: tk.map(() => vehicle.throttle_max * tmax), color: "#b33", dash: [6, 4], width: 1 },
  ]);
  timePlot("plot-tilt", "deg", tk, [
    { label: "tilt", y: tilt, color: "#1f5fbf" },
    { label: "pointing limit", y: tk.map(() => theta.pointing_deg), color: "#b33", dash: [6, 4], width: 1 },
  ]);
  timePlot("plot-mass", "kg", tr.t_s, [
    { label: "mass", y: tr.mass_kg, color: "#1f5fbf" },
    { label: "dry mass", y: tr.t_s.map(() => vehicle.dry_mass_kg), color: "#b33", dash: [6, 4], width: 1 },
  ]);
  const speed = tr.v_mps.map((v) => Math.hypot(v[0], v[1], v[2]));
  timePlot("plot-speed", "m/s, m", tr.t_s, [
    { label: "speed", y: speed, color: "#1f5fbf" },
    { label: "v_max", y: tr.t_s.map(() => vehicle.v_max_mps), color: "#b33", dash: [6, 4], width: 1 },
    { label: "altitude", y: z, color: "#2a8a3a" },
    { label: "glideslope floor", y: tr.r_m.map((r) => Math.max(Math.abs(r[0]), Math.abs(r[1])) * cot), color: "#2a8a3a", dash: [6, 4], width: 1 },
  ]);
  drawTight(a, n);
}

function drawTight(a, n) {
  const svg = $("plot-tight");
  svg.replaceChildren();
  const s = a.strategy || {};
  const tight = new Set(s.tight || []);
  const predicted = s.predicted_tight ? new Set(s.predicted_tight) : null;
  const L = 96, cw = (860 - L - 4) / n, ch = 22;
  let offset = 0;
  FAMILIES.forEach(([name, count], row) => {
    const label = svgEl("text", { x: L - 6, y: row * ch + 15, "text-anchor": "end" });
    label.textContent = name;
    svg.appendChild(label);
    const c = count(n);
    for (let j = 0; j < c; j++) {
      const i = offset + j;
      const node = name === "dry_mass" ? n - 1 : j;
      const isT = tight.has(i), isP = predicted ? predicted.has(i) : isT;
      const cls = isT && isP ? "both" : isT ? "missed" : isP ? "extra" : "none";
      svg.appendChild(svgEl("rect", { x: L + node * cw, y: row * ch + 2, width: Math.max(cw - 1, 1), height: ch - 4, class: "cell " + cls }));
    }
    offset += c;
  });
}

// ---- start -------------------------------------------------------------------------------

async function start() {
  vehicle = await (await fetch("/v1/vehicle")).json();
  const q = new URLSearchParams(location.search);
  let theta = PRESETS.nominal, m0 = null;
  if (q.get("theta")) {
    try { theta = JSON.parse(q.get("theta")); } catch (e) { $("form-error").textContent = `theta in the URL is not JSON: ${e.message}`; }
  }
  if (q.get("m0_kg")) m0 = Number(q.get("m0_kg"));
  fillForm(theta, m0);
  $("theta-form").addEventListener("submit", (e) => { e.preventDefault(); solve("tpdg"); });
  $("full").addEventListener("click", () => solve("full"));
  document.querySelectorAll("[data-preset]").forEach((b) => b.addEventListener("click", () => {
    const p = b.dataset.preset;
    fillForm(p === "random" ? randomDraw() : PRESETS[p], null);
    solve("tpdg");
  }));
  await solve("tpdg");
}

start().catch((e) => setStatus("error", `start failed: ${e}`));
