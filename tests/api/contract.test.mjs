// The API against its OpenAPI document, checked by a contract tool that nobody here wrote: Prism
// (npm @stoplight/prism-cli) as a validating proxy in front of the real qbeamd. Every request of
// a session a client would make goes through it; with --errors, a request or a response that
// does not match the document comes back as Prism's own error, which fails the test. Responses
// Prism answers itself (a path or method the document lacks) are checked against the same
// Error schema here. The Error.code enum is checked against the codes the sources can send.
//   QBEAMD=build/release/daemon/qbeamd node --test tests/api/contract.test.mjs
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { spawn } from "node:child_process";
import { mkdtempSync, readFileSync, readdirSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { freePort } from "../../web/tests/support.mjs";

const source = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
const qbeamd = process.env.QBEAMD;
const prismBin = process.env.PRISM || join(source, "web", "node_modules", ".bin", "prism");
const spec = JSON.parse(readFileSync(join(source, "api", "openapi.json"), "utf8"));
assert.ok(qbeamd, "set QBEAMD to the qbeamd binary");

let dir;
let daemon;
let prism;
let direct;  // the daemon itself
let proxied;  // through Prism
const seen = [];  // "METHOD path -> status" of every exchange through Prism

/// Spawns `command` and resolves once its output matches `ready` (with the match).
function startAndWait(command, args, ready, what) {
  const child = spawn(command, args, { stdio: ["ignore", "pipe", "pipe"] });
  let log = "";
  const started = new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`${what} did not start: ${log}`)), 60000);
    const onData = (chunk) => {
      log += chunk;
      const m = log.match(ready);
      if (m) { clearTimeout(timer); resolve(m); }
    };
    child.stdout.on("data", onData);
    child.stderr.on("data", onData);
    child.on("exit", (code) => { clearTimeout(timer); reject(new Error(`${what} exited ${code}: ${log}`)); });
  });
  return { child, started, log: () => log };
}

before(async () => {
  dir = mkdtempSync(join(tmpdir(), "qbeam-contract-"));
  daemon = startAndWait(qbeamd, ["serve", "--http", "127.0.0.1:0", "--state-dir", join(dir, "state"),
    "--sim-speed", "400", "--set", "serve.start_mode=idle", "--set", "learn.until=trials", "--set", "learn.trials=2",
    "--set", "learn.max_iterations=60"], /API and dashboard on (http:\/\/127\.0\.0\.1:\d+)\//, "qbeamd");
  direct = (await daemon.started)[1];
  const port = await freePort();
  prism = startAndWait(prismBin, ["proxy", join(source, "api", "openapi.json"), direct, "--port", String(port),
    "--host", "127.0.0.1", "--errors"], /Prism is listening/, "prism");
  await prism.started;
  proxied = `http://127.0.0.1:${port}`;
});

after(async () => {
  for (const p of [prism, daemon]) {
    if (p && p.child.exitCode === null) {
      const exited = new Promise((r) => p.child.once("exit", r));
      p.child.kill("SIGTERM");
      await exited;
    }
  }
  if (dir) rmSync(dir, { recursive: true, force: true });
});

/// One exchange through Prism; fails on a contract violation. Resolves with status and body.
async function call(method, path, body, headers = {}) {
  const init = { method, headers: { ...headers } };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = typeof body === "string" ? body : JSON.stringify(body);
  }
  const res = await fetch(proxied + path, init);
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = text; }
  seen.push(`${method} ${path} -> ${res.status}`);
  const prismError = data && typeof data === "object" && typeof data.type === "string" && data.type.includes("stoplight.io/prism");
  assert.ok(!prismError, `${method} ${path}: ${JSON.stringify(data, null, 1)}`);
  return { status: res.status, data, headers: res.headers };
}

async function until(what, fn, timeoutMs = 60000) {
  const deadline = Date.now() + timeoutMs;
  while (Date.now() < deadline) {
    const value = await fn();
    if (value) return value;
    await new Promise((r) => setTimeout(r, 200));
  }
  throw new Error(`timed out waiting for ${what}`);
}

const codes = new Set(spec.components.schemas.Error.properties.error.properties.code.enum);
function assertError(data, code) {
  assert.equal(typeof data?.error?.message, "string", JSON.stringify(data));
  assert.ok(codes.has(data.error.code), `${data.error.code} is not in Error.code's enum`);
  if (code) assert.equal(data.error.code, code);
}

test("Error.code's enum is exactly the codes the daemon's sources can send", () => {
  const sent = new Set();
  const files = [];
  for (const top of ["daemon/src", "api/src"]) {
    const walk = (d) => {
      for (const e of readdirSync(d, { withFileTypes: true })) {
        const p = join(d, e.name);
        if (e.isDirectory()) walk(p);
        else if (/\.(cpp|hpp|in)$/.test(e.name)) files.push(p);
      }
    };
    walk(join(source, top));
  }
  const pattern = /(?:send_error\(\s*res,\s*(?:\d{3}|res\.status),\s*|ApiError\(\s*\d{3},\s*|\{\s*\d{3},\s*)"([a-z_]+)"/g;
  for (const f of files) {
    const text = readFileSync(f, "utf8");
    for (const m of text.matchAll(pattern)) sent.add(m[1]);
    const refusals = text.match(/kRefusalCodes\{([^}]*)\}/);
    if (refusals) for (const m of refusals[1].matchAll(/"([a-z_]+)"/g)) sent.add(m[1]);
  }
  assert.ok(sent.size > 30, `only ${sent.size} codes found: the pattern no longer matches the sources`);
  assert.deepEqual([...codes].sort(), [...sent].sort());
});

test("a fresh daemon's reads match the document", async () => {
  const status = await call("GET", "/api/v1/status");
  assert.equal(status.status, 200);
  assert.equal(status.data.learning.session, null);  // null before the first session
  for (const path of ["/api/v1/health", "/api/v1/config", "/api/v1/q", "/api/v1/policy",
    "/api/v1/trials", "/api/v1/telemetry?limit=5", "/api/v1/openapi.json", "/api/v1/calibration"]) {
    const r = await call("GET", path);
    assert.ok([200, 404, 503].includes(r.status), `${path}: ${r.status}`);
  }
  const none = await call("GET", "/api/v1/network");
  assert.equal(none.status, 404);
  assertError(none.data, "no_network");
  const noTrial = await call("GET", "/api/v1/trials/s0009-t0009");
  assert.equal(noTrial.status, 404);
});

test("a session, its trials, Q, the network and the modes match the document", async () => {
  // A long session, so that it is still running when the refusals are asked for; then stopped.
  const long = await call("POST", "/api/v1/trials", { trials: 50, max_iterations: 1000, seed: 3 });
  assert.equal(long.status, 202);
  const busy = await call("POST", "/api/v1/trials", {});
  assert.equal(busy.status, 409);
  assertError(busy.data, "learning");
  const refused = await call("PUT", "/api/v1/mode", { mode: "pid", setpoint_cm: 20 });
  assert.equal(refused.status, 409);
  assertError(refused.data, "learning");
  assert.equal((await call("POST", "/api/v1/trials/stop")).status, 200);
  // A short one that completes: its policy and network are installed.
  assert.equal((await call("POST", "/api/v1/trials", { trials: 2, max_iterations: 60, seed: 4 })).status, 202);
  await until("the session's end", async () => {
    const s = (await call("GET", "/api/v1/status")).data;
    return s.learning.session?.state === "completed" && s.learning.gate && s.mode === s.learning.gate.chosen;
  });
  const list = await call("GET", "/api/v1/trials?offset=0&limit=100");
  assert.ok(list.data.trials.length >= 2);
  assert.equal((await call("GET", `/api/v1/trials/${list.data.trials[0].id}`)).status, 200);
  const q = await call("GET", "/api/v1/q");
  assert.equal((await call("PUT", "/api/v1/q", q.data)).status, 200);  // a download uploads as is
  const network = await call("GET", "/api/v1/network");
  assert.equal(network.status, 200);
  assert.equal((await call("PUT", "/api/v1/network", network.data)).status, 200);
  assert.equal((await call("POST", "/api/v1/network/train")).status, 200);
  assert.equal((await call("POST", "/api/v1/evaluate", { start_cm: 10 })).status, 200);
  for (const body of [{ mode: "pid", setpoint_cm: 15 }, { mode: "lqr", setpoint_cm: 25 },
    { mode: "manual", angle_deg: 1.5 }, { mode: "idle" }]) {
    assert.equal((await call("PUT", "/api/v1/mode", body)).status, 200, JSON.stringify(body));
  }
  assert.equal((await call("PATCH", "/api/v1/config", { "learn.trials": 3 })).status, 200);
  assert.equal((await call("DELETE", "/api/v1/q")).status, 200);
  const untrained = await call("PUT", "/api/v1/mode", { mode: "tabular" });
  assert.equal(untrained.status, 409);
  assertError(untrained.data, "no_policy");
});

test("an identification, its progress, its result, its stop and its refusals match the document", async () => {
  const noProfile = await call("GET", "/api/v1/identification/profile");
  assert.equal(noProfile.status, 404);
  assertError(noProfile.data, "not_found");
  const nothing = await call("POST", "/api/v1/identification/stop");
  assert.equal(nothing.status, 409);
  assertError(nothing.data, "not_identifying");
  const started = await call("POST", "/api/v1/identification", { duration_s: 12, seed: 2 });
  assert.equal(started.status, 202);
  assert.equal(started.data.state, "recording");
  const done = await until("the fit", async () => {
    const r = await call("GET", "/api/v1/identification");
    return r.data.state === "completed" && r.data;
  });
  assert.equal(done.result.periods, 600);
  const profile = await call("GET", "/api/v1/identification/profile");
  assert.equal(profile.status, 200);
  assert.deepEqual(profile.data, done.result.profile);
  const long = await call("POST", "/api/v1/identification", { duration_s: 3600 });
  assert.equal(long.status, 202);
  assert.equal((await call("GET", "/api/v1/status")).data.mode, "identify");
  const again = await call("POST", "/api/v1/identification", {});
  assert.equal(again.status, 409);
  assertError(again.data, "identifying");
  const stopped = await call("POST", "/api/v1/identification/stop");
  assert.equal(stopped.status, 200);
  assert.equal(stopped.data.state, "stopped");
});

test("the e-stop, its refusal of other modes and the reset match the document", async () => {
  assert.equal((await call("POST", "/api/v1/estop")).status, 200);
  const latched = await call("PUT", "/api/v1/mode", { mode: "idle" });
  assert.equal(latched.status, 409);
  assertError(latched.data, "fault_latched");
  assert.equal((await call("POST", "/api/v1/fault/reset")).status, 200);
  const again = await call("POST", "/api/v1/fault/reset");
  assert.equal(again.status, 409);
  assertError(again.data, "no_fault");
  const notLearning = await call("POST", "/api/v1/trials/stop");
  assert.equal(notLearning.status, 409);
  assertError(notLearning.data, "not_learning");
  const metrics = await call("GET", "/metrics");
  assert.equal(metrics.status, 200);
  assert.match(metrics.data, /^# HELP qbeam_/m);
});

test("what the daemon refuses before a route runs is the documented Error", async () => {
  // Sent to the daemon itself: Prism answers these on its own (its 404 and 405), or refuses to
  // forward a body the document says is wrong, so the daemon's answer is checked here.
  const check = async (method, path, init, status, code) => {
    const res = await fetch(direct + path, { method, ...init });
    assert.equal(res.status, status, `${method} ${path}`);
    assertError(await res.json(), code);
    return res;
  };
  const wrongMethod = await check("DELETE", "/api/v1/status", {}, 405, "method_not_allowed");
  assert.equal(wrongMethod.headers.get("allow"), "GET");
  assert.ok(spec.paths["/api/v1/status"].get.responses["405"], "405 is declared");
  await check("GET", "/api/v1/nope", {}, 404, "not_found");
  await check("PUT", "/api/v1/mode", { headers: { "Content-Type": "application/json" }, body: "{" }, 400, "invalid_json");
  await check("PUT", "/api/v1/mode", { headers: { "Content-Type": "application/json" }, body: '{"mode": "bogus"}' }, 400, "invalid_field");
  await check("POST", "/api/v1/trials", { headers: { "Content-Type": "text/plain" }, body: "{}" }, 415, "unsupported_media_type");
  console.log(`${seen.length} exchanges through Prism, none a violation:\n  ${seen.join("\n  ")}`);
});
