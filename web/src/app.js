// The qbeam dashboard: drives only the public REST API (docs/API.md), from the daemon's origin.
import uPlot from "./vendor/uPlot.esm.js";

const $ = (id) => document.getElementById(id);
const API = "api/v1";
let token = localStorage.getItem("qbeam-token") || "";

// --- the API ---------------------------------------------------------------------------------

async function call(method, path, body) {
  const headers = {};
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (token && method !== "GET") headers.Authorization = `Bearer ${token}`;
  const res = await fetch(`${API}/${path}`, {
    method,
    headers,
    body: body === undefined ? undefined : typeof body === "string" ? body : JSON.stringify(body),
  });
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = null; }
  if (res.status === 401 || res.status === 403) {
    $("auth-text").textContent = res.status === 401
      ? "This change needs the daemon's token (every change but the emergency stop does):"
      : "The daemon refused that token; enter its token:";
    $("auth").hidden = false;
  }
  if (!res.ok) {
    const error = new Error(forPeople(data?.error?.message ?? `${method} ${path}: HTTP ${res.status}`));
    error.code = data?.error?.code;
    throw error;
  }
  return data;
}

/// The daemon's messages name API requests (they are written for curl as much as for this
/// page); on the page they name the control that does the same. Longest first.
const controls = [
  [/POST \/api\/v1\/identification\/stop/g, "press Stop under Identification"],
  [/POST \/api\/v1\/identification/g, "Identify"],
  [/send "stop_learning": true to end it, or POST \/api\/v1\/trials\/stop first/g, "confirm the switch to end it, or press Stop under Learning first"],
  [/POST \/api\/v1\/fault\/reset/g, "press Reset in the safe-mode banner"],
  [/POST \/api\/v1\/trials\/stop/g, "press Stop under Learning"],
  [/POST \/api\/v1\/trials\/continue/g, "press Continue under Learning"],
  [/POST \/api\/v1\/trials/g, "Start session under Learning"],
  [/POST \/api\/v1\/network\/train or PUT one/g, "press Fit network to policy, or upload one"],
  [/POST \/api\/v1\/network\/train/g, "Fit network to policy"],
  [/train or PUT \/api\/v1\/network first/g, "fit or upload a network first"],
  [/PUT \/api\/v1\/network/g, "Upload network"],
  [/send "accept_failed_gate": true to drive with it anyway/g, "confirm to drive with it anyway"],
  [/this request needs 'Authorization: Bearer <token>'/g, "this change needs the daemon's token (the field under the header)"],
  // A refused field is named by the control that holds it, in that control's unit.
  [/^angle_deg:/, "Angle, deg (manual):"],
  [/^setpoint_cm:/, "Setpoint, cm:"],
  [/^duration_s:/, "Record, s:"],
  [/^period_s:/, "Period, s:"],
  [/^start_cm:/, "Start, cm:"],
  [/^max_iterations:/, "Max iterations:"],
  [/^trials:/, "Trials:"],
  [/^seed:/, "Seed:"],
];
function forPeople(message) {
  return controls.reduce((text, [pattern, words]) => text.replace(pattern, words), message);
}

/// The error banner: until the next action that succeeds, or 8 s. An e-stop that did not reach
/// the daemon has a banner of its own (estopFailed), which nothing else clears.
function showError(error) {
  const el = $("error");
  el.textContent = error.message;
  el.hidden = false;
  clearTimeout(showError.timer);
  showError.timer = setTimeout(() => { el.hidden = true; }, 8000);
}
/// The e-stop did not reach the daemon: said loudly until an e-stop gets through or the person
/// presses Reset and it is taken; no other action clears it.
function estopFailed(message) {
  $("estop-failed").textContent = message;
  $("estop-failed").hidden = false;
}
function estopReached() {
  $("estop-failed").hidden = true;
}
function clearError() {
  clearTimeout(showError.timer);
  $("error").hidden = true;
}

/// A number field's value, or an error that names the field by its label and says what it takes,
/// in the field's own unit: an empty field is never sent as 0. `optional`: empty gives null.
function field(id, label, min, max, { unit = "", whole = false, optional = false } = {}) {
  const text = $(id).value.trim();
  if (text === "" && optional) return null;
  const value = Number(text);
  const kind = whole ? "a whole number" : "a number";
  if (text === "" || !Number.isFinite(value) || value < min || value > max || (whole && !Number.isInteger(value))) {
    const show = (v) => String(v).replace("-", "−");
    const span = `${kind} from ${show(min)} to ${show(max)}${unit}`;
    throw new Error(`${label}: ${text === "" ? "empty; enter" : `"${text}" is not`} ${span}${optional ? ", or leave it empty" : ""}.`);
  }
  return value;
}

/// A person's action: its failure is shown, its success clears an earlier failure.
const act = (fn) => async (...args) => {
  try {
    await fn(...args);
    clearError();
  } catch (e) {
    showError(e);
  }
};
/// The page's own polling: a failure says the daemon is out of reach, in the mode badge too.
const poll = (fn) => async (...args) => {
  try {
    await fn(...args);
  } catch (e) {
    $("mode").textContent = "no contact";
    $("mode").dataset.mode = "unknown";
    showError(new Error(`No contact with the daemon: ${e.message}`));
  }
};

// --- charts ----------------------------------------------------------------------------------

function chart(el, series, axes, height = 240, extra = {}) {
  const width = Math.max(280, el.clientWidth || el.parentElement.clientWidth || 400);
  const opts = { width, height, series: [{}, ...series], axes, legend: { live: false }, ...extra };
  const plot = new uPlot(opts, [[], ...series.map(() => [])], el);
  new ResizeObserver(() => plot.setSize({ width: Math.max(280, el.clientWidth), height })).observe(el);
  return plot;
}

const colors = { tabular: "#8e44ad", network: "#1f6feb", pid: "#2e7d32", lqr: "#ef6c00" };

// --- the live scope: the last 30 s of the event stream ---------------------------------------

const WINDOW_S = 30;
const scope = { t: [], position: [], setpoint: [], angle: [], count: 0 };
const scopePlot = chart($("scope"), [
  { label: "position, cm", stroke: "#1f6feb", width: 2 },
  { label: "setpoint, cm", stroke: "#2e7d32", dash: [6, 4] },
  { label: "beam angle, deg", stroke: "#ef6c00", scale: "deg" },
], [
  {
    label: "s ago",
    values: (u, ticks) => {
      const digits = ticks.length && Math.abs(ticks[0]) < 10 ? 1 : 0;
      return ticks.map((t) => (t <= 0 ? (-t).toFixed(digits) : ""));
    },
  },
  { label: "cm", scale: "y" },
  { label: "deg", scale: "deg", side: 1, grid: { show: false } },
], 280, { scales: { x: { time: false }, y: { range: [0, 40] }, deg: { range: [-21, 21] } } });

let drawPending = false;
function drawScope() {
  drawPending = false;
  const now = performance.now() / 1000;
  while (scope.t.length && scope.t[0] < now - WINDOW_S) {
    for (const k of ["t", "position", "setpoint", "angle"]) scope[k].shift();
  }
  scopePlot.setData([scope.t.map((t) => t - now), scope.position, scope.setpoint, scope.angle]);
  $("scope").dataset.samples = String(scope.count);
}

// The stream's state as the header shows it: live only while samples arrive.
let lastSampleAt = 0;
let staleAfterMs = 2000;  // 4 wall-clock periods, at least 2 s (from the status)
function showConnection(state, text) {
  $("connection").textContent = text;
  $("connection").dataset.state = state;
}

function openStream() {
  const stream = new EventSource(`${API}/telemetry/stream`);
  stream.onopen = () => { lastSampleAt = performance.now(); showConnection("live", "live"); };
  stream.onerror = () => showConnection("reconnecting", "reconnecting…");
  // The daemon restarted under the page: its sequence numbers start again, so does the scope.
  stream.addEventListener("restart", () => {
    for (const k of ["t", "position", "setpoint", "angle"]) scope[k].length = 0;
    showConnection("live", "live (the daemon restarted)");
  });
  setInterval(() => {
    if (stream.readyState === EventSource.OPEN && performance.now() - lastSampleAt > staleAfterMs) {
      showConnection("stale", `stale: no sample for ${((performance.now() - lastSampleAt) / 1000).toFixed(0)} s`);
    }
  }, 500);
  stream.onmessage = (event) => {
    lastSampleAt = performance.now();
    if ($("connection").dataset.state !== "live") showConnection("live", "live");
    const s = JSON.parse(event.data);
    scope.t.push(performance.now() / 1000);
    scope.position.push(s.position_cm);
    scope.setpoint.push(s.setpoint_cm);
    scope.angle.push(s.angle_deg);
    scope.count += 1;
    $("position").textContent = `${s.position_cm.toFixed(1)} cm, ${s.angle_deg.toFixed(1)}°`;
    if (!drawPending) { drawPending = true; requestAnimationFrame(drawScope); }
  };
}

// --- status: mode, fault, health, progress ---------------------------------------------------

let last = { session: null, ended: -1, state: null, network: null, tabular: null };
// The mode selector follows the loop's mode until the person picks one (then until Apply).
let modePicked = false;
// The learning form's fields hold the daemon's defaults (GET /config) until the person types.
const typed = new Set();
let beamLengthCm = 40;

/// What latched safe (status.fault.reason), in a person's words.
const latchedBy = {
  estop: "the emergency stop",
  mode_safe: "safe, picked as the mode",
  no_sample: "the rig: no sensor report for too long",
  serial_error: "the rig: a serial read or write failed",
  hangup: "the rig: its USB link went away",
  out_of_range: "the rig: the reading is off the calibrated beam",
  stuck_sensor: "the rig: the reading did not move while the beam tilted",
  board_reset: "the rig: the board rebooted",
};

function healthRow(name, value) { return `<tr><td>${name}</td><td>${value}</td></tr>`; }

/// The gate's verdict at the newest session's end: which controller drives, and why.
function showGate(gate, learning) {
  const el = $("gate");
  el.hidden = !gate;
  if (!gate) return;
  const tests = gate.tests.map((t) => `${t.controller} ${t.passed ? "passed" : "failed"} (settled from ${t.settled} of ${t.starts} starts${t.end_stops ? `, end stop from ${t.end_stops}` : ""})`);
  // learn.until=gate: the session after the one tested is its next round, and nothing drives yet.
  const session = learning.session;
  const goesOn = learning.active && session && session.round > 1 && gate.session === session.id - 1;
  el.dataset.verdict = goesOn ? "goes_on" : gate.held_by_fallback ? "fallback" : "passed";
  el.textContent = `Gate, session ${gate.session}: ${tests.join("; ")}. ` +
    (goesOn ? `Neither drives: learning goes on in round ${session.round}.`
      : gate.held_by_fallback ? `${gate.wanted} was not switched to; ${gate.chosen} holds the ball.` : `${gate.chosen} drives.`);
}

// The time a session's trials take on this page's clock: when the page first saw the session and
// how many trials had ended then. About as good as the trials so far are like the rest.
const pace = { session: null, since: 0, ended: 0 };
function timeLeft(session, trials) {
  const now = performance.now() / 1000;
  if (pace.session !== session.id) Object.assign(pace, { session: session.id, since: now, ended: session.ended_trials });
  const done = session.ended_trials - pace.ended;
  if (done < 1) return "";
  const left = ((now - pace.since) / done) * Math.max(0, trials - session.ended_trials);
  return left < 90 ? `, about ${Math.max(1, Math.round(left))} s left` : `, about ${Math.round(left / 60)} min left`;
}
const capital = (text) => text[0].toUpperCase() + text.slice(1);

/// One line under the header: what the rig does now (with time left), or what came of the last
/// session and what a person can do next.
function showNow(s) {
  const g = s.learning;
  const session = g.session;
  const gate = g.gate;
  let state = "";
  let text;
  let drive = null;
  if (s.fault.latched) {
    state = "safe";
    text = `Safe: latched by ${latchedBy[s.fault.reason] ?? s.fault.reason}; the beam is level. Press Reset in the banner below when the rig is safe.`;
  } else if (s.commissioning.state === "starting" || s.commissioning.state === "running") {
    state = "commissioning";
    text = `Commissioning the rig: step ${s.commissioning.step ?? 1} of 4; nobody needs to touch it (the Commissioning panel shows each step). The e-stop stops it and levels the beam.`;
  } else if (s.identification.state === "recording" || s.identification.state === "fitting") {
    text = s.identification.state === "recording" ? "Identifying: recording the plant's response to random steps (the Identification panel shows how far)." : "Identifying: fitting the model to the record.";
  } else if (g.active && session) {
    const round = session.round > 1 ? `round ${session.round}, ` : "";
    text = `Learning: ${round}trial ${g.trial} of ${g.trials}${timeLeft(session, g.trials)}; ${g.settled_trials} settled so far.`;
    if (session.round > 1) text += " Earlier rounds' controllers failed the six-start test, so learning goes on.";
  } else if (session && session.state === "completed" && session.outcome) {
    const fellBack = gate && gate.session === session.id && gate.held_by_fallback && !gate.overridden_by;
    state = fellBack ? "fallback" : "done";
    text = `Done: ${capital(session.outcome)}.`;
    const failed = fellBack ? gate.tests.find((t) => t.controller === gate.wanted && !t.passed) : null;
    if (failed && s.controllers[gate.wanted]) drive = gate.wanted;
  } else {
    text = `${capital(s.mode)}: ${modeWords[s.mode] ?? ""}`;
  }
  $("now").dataset.state = state;
  $("now-text").textContent = text;
  $("now-learn").hidden = g.active || s.fault.latched || state === "commissioning";
  $("now-learn").textContent = session ? "Learn again" : "Start learning";
  $("now-drive").hidden = !drive;
  $("now-drive").dataset.mode = drive ?? "";
  $("now-drive").textContent = drive ? `Drive the ${drive} anyway` : "";
}
const modeWords = {
  idle: "the beam is held level; start learning, or pick a controller under Control.",
  tabular: "the learned table drives the beam.",
  network: "the learned network drives the beam.",
  pid: "the PID baseline holds the ball at the setpoint.",
  lqr: "the LQR baseline holds the ball at the setpoint.",
  manual: "the beam is held at the angle under Control.",
  learn: "learning.",
  identify: "identifying the plant.",
};

async function pollStatus() {
  const s = await call("GET", "status");
  showNow(s);
  $("mode").textContent = s.mode;
  $("mode").dataset.mode = s.mode;
  if (!modePicked && document.activeElement !== $("mode-select")) $("mode-select").value = s.mode;
  showGate(s.learning.gate, s.learning);
  // A daemon with a token says so: the field is there before the first change is refused.
  if (s.writes_need_token && !token) $("auth").hidden = false;
  $("fault").hidden = !s.fault.latched;
  $("fault-text").textContent = s.fault.latched ? `Safe mode latched by ${latchedBy[s.fault.reason] ?? s.fault.reason}: the beam is level.` : "";
  const p = s.persistence;
  $("persistence").hidden = p.ok;
  $("persistence-text").textContent = p.ok ? "" : !p.writable
    ? `The state directory cannot be written: nothing learned is saved (${p.last_error}).`
    : `Not saving ${p.unsaved.join(", ")} since ${p.since}: ${p.last_error}`;
  if (document.activeElement !== $("setpoint") && $("setpoint").value === "") $("setpoint").value = s.baseline_setpoint_cm;
  const l = s.loop;
  staleAfterMs = Math.max(2000, 4000 * l.wall_period_s);
  $("health").innerHTML = [
    healthRow("plant", `${s.plant.kind}${s.plant.kind === "simulated" ? `, ×${s.plant.sim_speed}` : ""}`),
    healthRow("scheduling", l.realtime ? "SCHED_FIFO" : "SCHED_OTHER"),
    healthRow("period", `${l.period_s} s`),
    healthRow("wake-up latency p99 / max", `${l.wakeup_latency_us.p99} / ${l.wakeup_latency_us.max.toFixed(0)} µs`),
    healthRow("compute p99", `${l.compute_time_us.p99} µs`),
    // An overrun: a period that ended after the next one was due. Its count alone says little
    // without the periods it is of; a few per session on a shared desktop are harmless.
    healthRow("overruns", `${l.overruns} of ${l.periods} periods (${number(l.periods ? (100 * l.overruns) / l.periods : 0, 2)} %) ended late`),
    healthRow("telemetry drops", l.telemetry_drops),
    healthRow("controllers", `${s.controllers.tabular ? "tabular " : ""}${s.controllers.network ? "network" : ""}` || "none"),
    healthRow("version", s.version),
  ].join("");
  const g = s.learning;
  const session = g.session;
  // A later round of learning until the gate passes (learn.until=gate) says which; a completed
  // session says what came of it, so "trials settled" never stands alone beside a failed gate.
  const round = session && session.round > 1
    ? `, round ${session.round} after ${session.rounds_trials} trials${session.restarts ? `, ${session.restarts} fresh Q` : ""}` : "";
  $("progress").textContent = g.active
    ? `Session ${session.id} (seed ${session.seed}${round}): trial ${g.trial} of ${g.trials}, iteration ${g.iteration} of ${g.max_iterations}; ${g.settled_trials} settled so far.`
    : session ? `Session ${session.id} (seed ${session.seed}${round}) ${session.state}: ${session.settled_trials} of ${session.ended_trials} trials settled during learning.${session.outcome ? ` ${session.outcome[0].toUpperCase()}${session.outcome.slice(1)}.` : ""}` : "No session yet.";
  // Before each trial the ball goes to its start (learn.placement): the baseline carries it, or
  // the page asks the person and Continue starts the trial.
  const placement = g.active ? g.placement : null;
  $("placement").hidden = !placement;
  $("placement").textContent = placement ? forPeople(placement.message) + "." : "";
  $("placement").dataset.state = placement ? placement.state : "";
  $("learn-continue").hidden = !placement || placement.state === "placing";
  $("progress").dataset.session = session ? String(session.id) : "";
  $("progress").dataset.state = session ? session.state : "";
  const ended = session ? session.ended_trials : 0;
  const state = session ? session.state : null;
  if ((session && session.id) !== last.session || ended !== last.ended || state !== last.state) {
    // A new session, a trial ended, a session completed (its policy and network refitted): the
    // trials, Q, the policy and the network's curve all change together.
    const newSession = (session && session.id) !== last.session;
    last.session = session && session.id;
    last.ended = ended;
    last.state = state;
    await loadQ();  // first: the actions' range that the policy's chart and maps use
    await Promise.all([loadTrials(), loadPolicy(), newSession ? loadDefaults() : null]);
  }
  // The commissioning's panel follows its state; while it runs, every poll.
  const commissioning = s.commissioning;
  const rig = s.plant.kind === "firmata";
  if (commissioning.state !== last.commissioning || rig !== last.rig ||
      commissioning.state === "starting" || commissioning.state === "running") {
    last.commissioning = commissioning.state;
    last.rig = rig;
    await loadCommissioning(rig);
  }
  // The identification's panel follows its state; while it records or fits, every poll.
  const ident = s.identification;
  if (ident.state !== last.ident || ident.state === "recording" || ident.state === "fitting") {
    last.ident = ident.state;
    await loadIdentification();
  }
  if (s.controllers.network !== last.network || s.controllers.tabular !== last.tabular) {
    last.network = s.controllers.network;
    last.tabular = s.controllers.tabular;
    await loadPolicy();
  }
}

// --- learning: sessions, every trial, one trial's trajectory ---------------------------------

const trialsPlot = chart($("trials-chart"), [
  { label: "settled", stroke: "#2e7d32", fill: "#2e7d32", paths: () => null, points: { show: true, size: 8, fill: "#2e7d32" } },
  { label: "max iterations", stroke: "#c62828", paths: () => null, points: { show: true, size: 8, fill: "#fff" } },
  { label: "return", stroke: "#5d6873", dash: [4, 4], scale: "return" },
], [{ label: "trial", incrs: [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000] }, { label: "iterations" }, { label: "return", scale: "return", side: 1, grid: { show: false }, size: 70 }],
220, { scales: { x: { time: false } } });

const trajectoryPlot = chart($("trajectory"), [
  { label: "position, cm", stroke: "#1f6feb", width: 2 },
  { label: "angle, deg", stroke: "#ef6c00", scale: "deg" },
], [{ label: "t, s" }, { label: "cm" }, { label: "deg", scale: "deg", side: 1, grid: { show: false } }],
220, { scales: { x: { time: false } } });

// One session at a time: its trials numbered as the session numbers them. The newest session
// until the person picks another.
let sessionPicked = false;
let trialPicked = false;
$("session-select").onchange = () => { sessionPicked = true; act(loadTrials)(); };

async function loadTrials() {
  const list = await call("GET", "trials?offset=0&limit=1000");
  const sessionSelect = $("session-select");
  const newest = list.sessions.length ? list.sessions[list.sessions.length - 1].id : null;
  const shown = sessionPicked && list.sessions.some((s) => String(s.id) === sessionSelect.value)
    ? Number(sessionSelect.value) : newest;
  sessionSelect.innerHTML = list.sessions.map((s) => `<option value="${s.id}">session ${s.id} (${s.state}, ${s.ended_trials} trials)</option>`).join("");
  if (shown !== null) sessionSelect.value = String(shown);
  const trials = list.trials.filter((t) => t.session === shown);
  const x = trials.map((t) => t.trial);
  const settled = trials.map((t) => (t.ended === "settled" ? t.iterations : null));
  const capped = trials.map((t) => (t.ended === "settled" ? null : t.iterations));
  trialsPlot.setData([x, settled, capped, trials.map((t) => t.return)]);
  $("trials-chart").dataset.session = shown === null ? "" : String(shown);
  $("trials-chart").dataset.trials = String(trials.length);
  // The newest trial until the person picks one (then that one while it is listed).
  const select = $("trial-select");
  const chosen = select.value;
  select.innerHTML = trials.map((t) => `<option value="${t.id}">trial ${t.trial} (${t.ended}, ${t.iterations})</option>`).join("");
  if (trials.length) {
    const keep = trialPicked && trials.some((t) => t.id === chosen);
    if (!keep) trialPicked = false;
    select.value = keep ? chosen : trials[trials.length - 1].id;
    await loadTrajectory();
  }
}

async function loadTrajectory() {
  const id = $("trial-select").value;
  if (!id) return;
  const t = await call("GET", `trials/${id}`);
  $("trajectory").dataset.trial = id;
  const t0 = t.trajectory.t_s[0] ?? 0;
  trajectoryPlot.setData([t.trajectory.t_s.map((v) => v - t0), t.trajectory.position_cm, t.trajectory.angle_deg]);
}

// --- Q heat map -------------------------------------------------------------------------------

/// A number for a label: rounded, without trailing zeros' noise and without a minus on zero.
function number(value, digits) {
  const text = Number(value).toFixed(digits);
  return Number(text) === 0 ? (0).toFixed(digits) : text.replace("-", "−");
}
/// A bin as "lo to hi": "−15 to −13" reads where "-15--13" does not.
const range = (lo, hi, digits) => `${number(lo, digits)} to ${number(hi, digits)}`;

async function loadQ() {
  const q = await call("GET", "q");
  actionLimitDeg = Math.max(...q.action_angles_deg.map(Math.abs));
  const edges = q.state_edges_cm;
  const levels = q.position_levels;
  const vEdges = q.velocity_edges_cm_s;
  const vLevels = q.velocity_levels || 1;
  const head = `<tr><th>state</th>${q.action_angles_deg.map((a) => `<th>${number(a, 1)}°</th>`).join("")}</tr>`;
  const rows = q.values.map((row, s) => {
    // Position-major, as the daemon counts states: s = position level × velocity levels + velocity level.
    const p = Math.floor(s / vLevels);
    const v = s % vLevels;
    const name = `${range(edges[p], edges[p + 1], 1)} cm${vEdges ? `, ${range(vEdges[v], vEdges[v + 1], 0)} cm/s` : ""}`;
    const lo = Math.min(...row);
    const hi = Math.max(...row);
    const cells = row.map((value, a) => {
      const share = hi > lo ? (value - lo) / (hi - lo) : 0.5;
      const visits = q.visits[s][a];
      const color = visits > 0 ? `hsl(${Math.round(share * 120)}, 70%, ${90 - share * 30}%)` : "#f0f0f0";
      return `<td data-state="${s}" data-action="${a}" data-value="${value}" style="background:${color}" title="${visits} visits">${visits > 0 ? value.toFixed(0) : "–"}</td>`;
    }).join("");
    return `<tr><th data-position="${p}" data-velocity="${v}">${name}</th>${cells}</tr>`;
  });
  $("heatmap").innerHTML = head + rows.join("");
  $("heatmap").dataset.version = String(q.version);
}

// --- policy and network curve ----------------------------------------------------------------

// The largest beam angle an action takes (GET /q): the policy chart's range (±20° in the paper
// preset, ±6° in the fine one).
let actionLimitDeg = 20;
const policyPlot = chart($("policy-chart"), [
  { label: "tabular policy, deg", stroke: "#8e44ad", width: 2, paths: uPlot.paths.stepped({ align: 1 }) },
  { label: "network, deg", stroke: "#1f6feb", width: 2 },
], [{ label: "position, cm" }, { label: "deg" }], 240,
{ scales: { x: { time: false }, y: { range: () => [-1.05 * actionLimitDeg, 1.05 * actionLimitDeg] } } });

/// A signed share in [−1, 1] on a diverging scale: blue, white at 0, red (as Fig. 7's).
function diverging(x) {
  const f = Math.min(1, Math.abs(x));
  const end = x < 0 ? [33, 102, 172] : [178, 24, 43];
  const c = [247, 247, 247].map((w, i) => Math.round(w + f * (end[i] - w)));
  return `rgb(${c.join(",")})`;
}
/// The position × velocity maps (presets with velocity in the state): the greedy angle and the
/// visits, one cell per state, position up and velocity across.
function drawMaps(states) {
  const pBins = [...new Set(states.map((s) => s.position_cm[0]))].sort((a, b) => a - b);
  const vBins = [...new Set(states.map((s) => s.velocity_cm_s[0]))].sort((a, b) => a - b);
  const limit = actionLimitDeg;  // the actions' range, as the command line's Fig. 7
  const most = Math.max(1, ...states.map((s) => s.visits));
  const cw = 16;
  const ch = 8;
  const draw = (id, colour) => {
    const canvas = $(id);
    canvas.width = vBins.length * cw;
    canvas.height = pBins.length * ch;
    const g = canvas.getContext("2d");
    for (const s of states) {
      const col = vBins.indexOf(s.velocity_cm_s[0]);
      const row = pBins.length - 1 - pBins.indexOf(s.position_cm[0]);
      g.fillStyle = colour(s);
      g.fillRect(col * cw, row * ch, cw, ch);
    }
    canvas.dataset.cells = String(states.length);
    canvas.dataset.visited = String(states.filter((s) => s.visits > 0).length);
  };
  draw("map-angle", (s) => (s.visits > 0 && s.angle_deg !== null ? diverging(s.angle_deg / limit) : "#e6e6e6"));
  draw("map-visits", (s) => (s.visits > 0 ? `hsl(210, 70%, ${Math.round(92 - 62 * Math.log1p(s.visits) / Math.log1p(most))}%)` : "#e6e6e6"));
  const deg = (v) => `${number(v, 1)}°`;
  $("map-angle-legend").innerHTML = `<span class="swatch" style="background:${diverging(-1)}"></span> ${deg(-limit)} · <span class="swatch" style="background:${diverging(0)}"></span> level · <span class="swatch" style="background:${diverging(1)}"></span> ${deg(limit)}`;
  $("map-visits-legend").innerHTML = `<span class="swatch" style="background:hsl(210,70%,92%)"></span> 1 · <span class="swatch" style="background:hsl(210,70%,30%)"></span> ${most} (log scale)`;
}

async function loadPolicy() {
  const p = await call("GET", "policy");
  const withVelocity = p.states.some((s) => s.velocity_cm_s);
  $("q-maps").hidden = !withVelocity;
  if (withVelocity) drawMaps(p.states);
  $("policy-note").textContent = withVelocity
    ? "The tabular policy at rest: the states through 0 cm/s of the position × velocity map (the Q panel has the whole map); the network's curve at zero velocity too."
    : "";
  const x = p.network ? p.network.position_cm : Array.from({ length: 81 }, (_, i) => i * 0.5);
  // The tabular policy at rest: the state holding each position (and zero velocity).
  const atRest = p.states.filter((s) => !s.velocity_cm_s || (s.velocity_cm_s[0] <= 0 && s.velocity_cm_s[1] > 0));
  const tabular = x.map((pos) => {
    const s = atRest.find((st) => pos >= st.position_cm[0] && pos <= st.position_cm[1]);
    return s && s.angle_deg !== null ? s.angle_deg : null;
  });
  policyPlot.setData([x, tabular, p.network ? p.network.angle_deg : x.map(() => null)]);
  $("policy-chart").dataset.qVersion = String(p.q_version);  // which Q the chart shows
}

// --- step responses ---------------------------------------------------------------------------

let stepsPlot = null;
async function evaluate() {
  $("evaluate").disabled = true;
  try {
    const e = await call("POST", "evaluate", { start_cm: field("eval-start", "Start, cm", 0, beamLengthCm, { unit: " cm" }) });
    const names = e.controllers.map((c) => c.name);
    if (stepsPlot) stepsPlot.destroy();
    // The setpoint and the goal state's band beside the responses: "settled" means inside the band.
    const guides = [
      { label: "setpoint, cm", stroke: "#2e7d32", dash: [6, 4] },
      { label: "goal state", stroke: "#9aa5b1", dash: [2, 3] },
      { label: "", stroke: "#9aa5b1", dash: [2, 3] },
    ];
    stepsPlot = chart($("steps-chart"), [...names.map((n) => ({ label: n, stroke: colors[n], width: 2 })), ...guides],
      [{ label: "t, s" }, { label: "cm" }], 240, { scales: { x: { time: false } } });
    const t = e.controllers[0].response.t_s;
    const flat = (v) => t.map(() => v);
    stepsPlot.setData([t, ...e.controllers.map((c) => c.response.position_cm),
      flat(e.setpoint_cm), flat(e.goal_band_cm[0]), flat(e.goal_band_cm[1])]);
    $("steps-chart").dataset.setpoint = String(e.setpoint_cm);
    // Controllers whose responses coincide draw one line: say so, or one seems missing.
    const same = [];
    e.controllers.forEach((c, i) => e.controllers.slice(i + 1).forEach((d) => {
      const a = c.response.position_cm;
      const b = d.response.position_cm;
      if (a.length === b.length && a.every((v, k) => Math.abs(v - b[k]) < 1e-6)) same.push(`${c.name} and ${d.name}`);
    }));
    $("steps-note").textContent = same.length ? `${same.join("; ")} give the same response: their lines lie on top of each other.` : "";
    const fmt = (v, d = 2) => (v === null || v === undefined ? "—" : Number(v).toFixed(d));
    const row = (label, f, band = "goal_band") =>
      `<tr><td>${label}</td>${e.controllers.map((c) => `<td>${f(c[band])}</td>`).join("")}</tr>`;
    $("metrics").innerHTML = `<tr><th></th>${names.map((n) => `<th>${n}</th>`).join("")}</tr>` +
      row("settled in the goal state", (m) => (m.settled ? "yes" : "no")) +
      row("iterations", (m) => fmt(m.iterations, 0)) +
      row("settling time, s", (m) => fmt(m.settling_time_s)) +
      row("settled position, cm", (m) => fmt(m.settled_position_cm)) +
      row("overshoot, %", (m) => fmt(m.overshoot_pct, 1)) +
      row("IAE, cm·s", (m) => fmt(m.iae, 1)) +
      // The tight band on the simulated ball itself: a peak of the sensor's noise is no overshoot.
      row("ball settled in the tight band, s", (m) => (m.settled ? fmt(m.settling_time_s) : "no"), "ball_band") +
      row("ball's overshoot, %", (m) => fmt(m.overshoot_pct, 1), "ball_band") +
      `<tr><td>touched an end</td>${e.controllers.map((c) => `<td>${c.reached_end_stop ? "yes" : "no"}</td>`).join("")}</tr>`;
    // "Multiple tests": the same controllers from the gate's six starts (2 ... 38 cm of 40).
    const starts = [0.05, 0.125, 0.25, 0.75, 0.875, 0.95].map((f) => Math.round(f * beamLengthCm * 10) / 10);
    const runs = await Promise.all(starts.map((start_cm) => call("POST", "evaluate", { start_cm })));
    const cell = (c) => (c.goal_band.settled ? `held (${c.goal_band.iterations})` : "no");
    $("starts").innerHTML = `<tr><th>start, cm</th>${names.map((n) => `<th>${n}</th>`).join("")}</tr>` +
      runs.map((r, i) => `<tr><td>${starts[i]}</td>${r.controllers.map((c) => `<td data-held="${c.goal_band.settled}">${cell(c)}</td>`).join("")}</tr>`).join("");
  } finally {
    $("evaluate").disabled = false;
  }
}

// --- controls ---------------------------------------------------------------------------------

$("estop").onclick = async () => {
  try {
    await call("POST", "estop");
  } catch (e) {
    estopFailed(`EMERGENCY STOP DID NOT REACH THE DAEMON (${e.message}): the beam may still move. Cut the rig's power if it must not.`);
    return;
  }
  estopReached();
  clearError();
  await poll(pollStatus)();
};
$("fault-reset").onclick = act(() => call("POST", "fault/reset").then(() => { estopReached(); return pollStatus(); }));
/// An empty token keeps the field open; a token is tried on the next change, and a refusal opens
/// the field again (call()).
$("token-save").onclick = () => {
  token = $("token").value.trim();
  localStorage.setItem("qbeam-token", token);
  if (!token) {
    $("auth-text").textContent = "Enter the daemon's token (every change but the emergency stop needs it):";
    return;
  }
  $("auth").hidden = true;
};
$("mode-select").onchange = () => { modePicked = true; };
for (const id of ["trials", "max-iterations"]) $(id).oninput = () => typed.add(id);
/// The daemon's defaults for a session (learn.trials, learn.max_iterations) in the form's fields
/// the person has not typed in.
async function loadDefaults() {
  const values = (await call("GET", "config")).values;
  beamLengthCm = values["plant.beam_length_cm"] ?? beamLengthCm;
  if (!typed.has("trials")) $("trials").value = values["learn.trials"];
  if (!typed.has("max-iterations")) $("max-iterations").value = values["learn.max_iterations"];
}
$("mode-apply").onclick = act(async () => {
  const mode = $("mode-select").value;
  if (mode === "learn") return startSession();
  const body = { mode };
  if ($("mode").dataset.mode === "learn" && mode !== "safe") {
    // A mode ends the running session: only when the person says so.
    if (!window.confirm(`Switching to ${mode} ends the learning session that is running. Switch anyway?`)) return;
    body.stop_learning = true;
  }
  if (mode === "pid" || mode === "lqr") {
    const text = $("setpoint").value.trim();
    const cm = Number(text);
    if (text === "" || !Number.isFinite(cm) || cm < 0 || cm > beamLengthCm) {
      throw new Error(`Setpoint: enter the position ${mode} should hold, from 0 to ${beamLengthCm} cm.`);
    }
    body.setpoint_cm = cm;
  }
  if (mode === "manual") body.angle_deg = field("angle", "Angle, deg (manual)", -20, 20, { unit: "°" });
  try {
    await call("PUT", "mode", body);
  } catch (e) {
    // A controller that failed the gate drives only when the person says so.
    if (e.code !== "gate_failed" || !window.confirm(`${e.message}\n\nDrive with ${mode} anyway?`)) throw e;
    await call("PUT", "mode", { ...body, accept_failed_gate: true });
  }
  modePicked = false;  // applied: the selector follows the loop again
  await pollStatus();
});
async function startSession() {
  const body = {
    trials: field("trials", "Trials", 1, 1000000, { whole: true }),
    max_iterations: field("max-iterations", "Max iterations", 1, 10000000, { whole: true }),
  };
  const seed = field("seed", "Seed", 1, Number.MAX_SAFE_INTEGER, { whole: true, optional: true });
  if (seed !== null) body.seed = seed;
  await call("POST", "trials", body);
  await pollStatus();
}
$("learn-start").onclick = act(startSession);
$("now-learn").onclick = act(startSession);
// The gate failed the controller the daemon would have driven: the person may drive it anyway.
$("now-drive").onclick = act(async () => {
  const mode = $("now-drive").dataset.mode;
  if (!window.confirm(`The ${mode} controller failed the six-start test on the plant model: the ball may run to an end. Drive with it anyway?`)) return;
  await call("PUT", "mode", { mode, accept_failed_gate: true });
  await pollStatus();
});
$("learn-stop").onclick = act(() => call("POST", "trials/stop").then(pollStatus));
$("learn-continue").onclick = act(() => call("POST", "trials/continue").then(pollStatus));
$("trial-select").onchange = act(() => { trialPicked = true; return loadTrajectory(); });
$("q-refresh").onclick = act(loadQ);
$("evaluate").onclick = act(evaluate);
// What the daemon's gate said of a controller just put in (the answer's `gate`; null: gate off).
function gateNote(gate) {
  if (!gate) return "";
  const starts = `settled from ${gate.settled} of ${gate.starts} starts`;
  if (gate.passed) return ` Passed the gate (${starts}).`;
  const held = gate.fallback ? ` ${gate.fallback} holds the ball instead.` : "";
  return ` Failed the gate (${starts}): driving with it asks first.${held}`;
}

$("network-train").onclick = act(async () => {
  const fit = await call("POST", "network/train");
  $("network-status").textContent = `Fitted: RMSE ${fit.rmse_deg.toFixed(3)}°, ${fit.hidden} hidden units.${gateNote(fit.gate)}`;
  await loadPolicy();
});
$("network-upload").onchange = act(async (event) => {
  const file = event.target.files[0];
  if (!file) return;
  event.target.value = "";  // the same file may be picked again after a fix
  let result;
  try {
    result = await call("PUT", "network", await file.text());
  } catch (e) {
    // The line under the picker and the banner both say it was this upload, and what stays.
    const message = `Upload of ${file.name} refused: ${e.message}. The network that was installed is unchanged.`;
    $("network-status").textContent = message;
    $("network-status").dataset.outcome = "refused";
    throw new Error(message);
  }
  $("network-status").textContent = `Uploaded ${file.name}: ${result.hidden} hidden units, installed.${gateNote(result.gate)}`;
  $("network-status").dataset.outcome = "installed";
  await loadPolicy();
});

// --- identification: record, fit, the fitted table, the profile -------------------------------

function identificationText(d) {
  const r = d.request;
  switch (d.state) {
    case "none": return "Not identified yet.";
    case "recording": return `Recording: ${d.recorded_s.toFixed(1)} s of ${r.duration_s} s at ${r.period_s} s a period (mode identify).`;
    case "fitting": return `Fitting the model to the record (${d.fitting_s.toFixed(0)} s so far; about 20 s for a minute's record)…`;
    case "completed": {
      const res = d.result;
      return `Fitted ${res.periods} periods: residual ${res.fit_rms_cm.toFixed(3)} cm, ` +
        `${res.validation_rms_cm.toFixed(3)} cm on the part not fitted. Saved in ${d.saved_in}.` +
        (d.message && d.message.startsWith("warning") ? ` ${forPeople(d.message)}.` : "");
    }
    default: return `Identification ${d.state}: ${forPeople(d.message ?? "")}.`;
  }
}

async function loadIdentification() {
  const d = await call("GET", "identification");
  const busy = d.state === "recording" || d.state === "fitting";
  $("ident-state").textContent = identificationText(d);
  $("ident-state").dataset.state = d.state;
  $("ident-start").disabled = busy;
  $("ident-stop").hidden = d.state !== "recording";
  $("ident-progress").hidden = d.state !== "recording";
  $("ident-progress").value = d.progress ?? 0;
  $("ident-profile").hidden = !d.result;
  if (!d.result) {
    $("ident-table").innerHTML = "";
    return;
  }
  const simulated = d.result.parameters.some((p) => p.truth !== null);
  const cell = (v, digits = 4) => (v === null || v === undefined ? "–" : number(v, digits));
  $("ident-table").innerHTML =
    `<tr><th>parameter</th><th>fitted</th><th>± 1σ</th><th>from</th>${simulated ? "<th>truth</th>" : ""}</tr>` +
    d.result.parameters.map((p) => `<tr data-key="${p.key}"><td>${p.key} (${p.unit})</td>` +
      `<td>${cell(p.value)}</td><td>${p.excited ? cell(p.sigma) : "not excited"}</td><td>${cell(p.initial)}</td>` +
      `${simulated ? `<td>${cell(p.truth)}</td>` : ""}</tr>`).join("");
}

$("ident-start").onclick = act(async () => {
  await call("POST", "identification", {
    duration_s: field("ident-duration", "Record, s", 12, 3600, { unit: " s" }),
    period_s: field("ident-period", "Period, s", 0.005, 0.5, { unit: " s" }),
  });
  await loadIdentification();
  await pollStatus();
});
$("ident-stop").onclick = act(() => call("POST", "identification/stop").then(loadIdentification));

// --- commissioning: identify, learn on the rig's model, deploy, verify -------------------------

const commissionSteps = ["identify", "learn", "deploy", "verify"];

function commissioningText(d, rig) {
  if (!rig && (d.state === "none" || d.state === "completed" || d.state === "failed" || d.state === "stopped")) {
    return "Commissioning needs the rig: this daemon runs the simulated plant (qbeamd serve --plant firmata --serial DEVICE).";
  }
  const newest = d.lines.length ? d.lines[d.lines.length - 1] : "";
  switch (d.state) {
    case "none": return "Not commissioned yet.";
    case "starting": return "Handing the rig over: the beam is levelled and the loop stops.";
    case "running": return `Step ${d.step ?? 1} of 4 (${d.step_name ?? "identify"}): ${newest}`;
    case "completed": return `Commissioned: ${d.lines.find((l) => l.startsWith("commissioned in")) ?? newest}`;
    case "stopped": {
      // Step 1 says when it corrected calibration.json; a stop after that leaves it corrected.
      const corrected = d.lines.some((l) => l.includes("linkage corrected ("));
      const left = corrected
        ? ", calibration.json holds the linkage the rig showed (the one before is commissioning/calibration.before.json: copy it back to undo), and the earlier commissioning, if any, is otherwise unchanged"
        : " and the earlier commissioning, if any, is unchanged";
      return `Stopped by ${d.stopped_by ?? "a request"}; the beam is level${left}.`;
    }
    default: return `Failed: ${newest}`;
  }
}

async function loadCommissioning(rig) {
  const d = await call("GET", "commissioning");
  const busy = d.state === "starting" || d.state === "running";
  $("commission-state").textContent = commissioningText(d, rig);
  $("commission-state").dataset.state = d.state;
  $("commission-start").disabled = busy || !rig;
  $("commission-stop").hidden = !busy;
  $("commission-steps").innerHTML = commissionSteps.map((name, i) => {
    const step = i + 1;
    const now = d.step ?? 0;
    const state = step < now || d.state === "completed" ? "done"
      : step === now ? (busy ? "running" : d.state) : "waiting";
    return `<li data-step="${name}" data-state="${state}">${name}</li>`;
  }).join("");
  $("commission-lines").hidden = d.lines.length === 0;
  $("commission-lines").textContent = d.lines.join("\n");
  $("commission-lines").scrollTop = $("commission-lines").scrollHeight;  // the newest line in view
}

$("commission-start").onclick = act(async () => {
  await call("POST", "commissioning", {
    hold_s: field("commission-hold", "Hold, s", 5, 3600, { unit: " s" }),
    stop_learning: true,  // the panel says so: a session under way ends first, its Q kept
  });
  await loadCommissioning(true);
});
$("commission-stop").onclick = act(() => call("POST", "commissioning/stop").then(() => loadCommissioning(true)));

// --- start ------------------------------------------------------------------------------------

openStream();
act(loadDefaults)();
poll(pollStatus)();
setInterval(poll(pollStatus), 500);
