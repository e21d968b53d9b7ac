// The dashboard in real headless Chromium (Debian's), driven by playwright-core, against the real
// qbeamd on the simulated plant. Screenshots of each panel go to $QBEAM_TEST_OUTPUT.
//   QBEAMD=build/release/daemon/qbeamd node --test web/tests/
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { createServer } from "node:http";
import { mkdtempSync, readFileSync, writeFileSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { output, startDaemon, stopDaemon, launchBrowser, until } from "./support.mjs";

let daemon;
let base;
let browser;
let page;
let dir;
const consoleErrors = [];

async function api(path, init) {
  const res = await fetch(`${base}/api/v1/${path}`, init);
  assert.ok(res.ok, `${path}: ${res.status} ${await res.clone().text()}`);
  return res;
}


before(async () => {
  dir = mkdtempSync(join(tmpdir(), "qbeam-web-"));
  ({ daemon, base } = await startDaemon(["--state-dir", join(dir, "state"), "--sim-speed", "30",
    "--set", "serve.start_mode=pid", "--set", "learn.trials=12", "--set", "learn.max_iterations=900"]));
  browser = await launchBrowser();
  page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  page.on("console", (msg) => { if (msg.type() === "error") consoleErrors.push(msg.text()); });
  page.on("pageerror", (error) => consoleErrors.push(String(error)));
  page.on("response", (res) => { if (res.status() >= 400) consoleErrors.push(`${res.status()} ${res.url()}`); });
  await page.goto(base + "/");
});

after(async () => {
  if (browser) await browser.close();
  if (daemon) await stopDaemon(daemon);
  rmSync(dir, { recursive: true, force: true });
});

async function shoot(panel) {
  await page.locator(`#panel-${panel}`).screenshot({ path: join(output, `dashboard-${panel}.png`) });
}

test("the page loads from the daemon with no console errors", async () => {
  await page.waitForSelector("#mode[data-mode='pid']");
  assert.equal(await page.title(), "qbeam");
  // The form shows the daemon's state and defaults, not the page's own.
  await until("the mode selector on the loop's mode", async () => (await page.inputValue("#mode-select")) === "pid");
  await until("the daemon's session defaults", async () => (await page.inputValue("#trials")) === "12");
  assert.equal(await page.inputValue("#max-iterations"), "900");
  assert.match(await page.locator("#health").innerText(), /SCHED_(FIFO|OTHER)/);
  assert.ok(await page.locator("#persistence").isHidden(), "everything is being saved");
  await page.screenshot({ path: join(output, "dashboard.png"), fullPage: true });
  await shoot("health");
  await shoot("control");
  assert.deepEqual(consoleErrors, []);
});

test("the scope moves with the live stream", async () => {
  const first = Number(await page.locator("#scope").getAttribute("data-samples"));
  await page.waitForTimeout(1500);
  const second = Number(await page.locator("#scope").getAttribute("data-samples"));
  assert.ok(second > first + 10, `samples ${first} → ${second}`);
  const reading = await page.locator("#position").innerText();
  assert.match(reading, /cm/);
  await shoot("scope");
});

test("a learning session started from the page shows its progress and trials", async () => {
  await page.fill("#trials", "3");
  await page.fill("#max-iterations", "60");
  await page.fill("#seed", "9");
  await page.click("#learn-start");
  await until("progress text", async () => /Session 1 \(seed \d+\): trial \d of 3/.test(await page.locator("#progress").innerText()));
  await until("the session to complete", async () => (await page.locator("#progress").getAttribute("data-state")) === "completed");
  const status = await (await api("status")).json();
  assert.equal(status.learning.session.id, 1);
  assert.equal(status.learning.session.trials, 3);
  await until("3 trials in the list", async () => (await page.locator("#trial-select option").count()) === 3);
  // Figs. 7-8 follow the new session: the chart shows the Q the policy route serves now.
  const policy = await (await api("policy")).json();
  await until("the policy chart on the new Q", async () =>
    (await page.locator("#policy-chart").getAttribute("data-q-version")) === String(policy.q_version));
  await shoot("learning");
  assert.deepEqual(consoleErrors, []);
});

test("a mode applied during learning asks first, and ends the session only when told to", async () => {
  await page.fill("#trials", "50");
  await page.fill("#max-iterations", "1000");
  await page.fill("#seed", "");
  await page.click("#learn-start");
  await page.waitForSelector("#mode[data-mode='learn']");
  await page.selectOption("#mode-select", "pid");
  const asked = [];
  page.once("dialog", (dialog) => { asked.push(dialog.message()); dialog.dismiss(); });
  await page.click("#mode-apply");
  await until("the question", async () => asked.length === 1);
  assert.match(asked[0], /ends the learning session/);
  await page.waitForTimeout(300);
  let status = await (await api("status")).json();
  assert.equal(status.mode, "learn", "a dismissed question changes nothing");
  assert.equal(status.learning.session.state, "running");
  page.once("dialog", (dialog) => { asked.push(dialog.message()); dialog.accept(); });
  await page.click("#mode-apply");
  await page.waitForSelector("#mode[data-mode='pid']");
  status = await (await api("status")).json();
  assert.equal(status.learning.session.state, "stopped");
  assert.equal(asked.length, 2);
  assert.deepEqual(consoleErrors, []);
});

test("an empty setpoint is named, not run as 0 cm", async () => {
  await page.selectOption("#mode-select", "lqr");
  const before = (await (await api("status")).json()).mode;
  await page.evaluate(() => {
    document.getElementById("setpoint").value = "";
    document.getElementById("mode-apply").click();
  });
  await until("the error", async () => /Setpoint: enter the position lqr should hold/.test(await page.locator("#error").innerText()));
  assert.equal((await (await api("status")).json()).mode, before, "nothing was sent");
  await page.fill("#setpoint", "21");
  await page.click("#mode-apply");
  await page.waitForSelector("#mode[data-mode='lqr']");
  assert.equal((await (await api("status")).json()).setpoint_cm, 21);
  assert.deepEqual(consoleErrors, []);
});

test("a reloaded page shows the loop's mode, safe included, and the patched defaults", async () => {
  assert.equal((await api("config", { method: "PATCH", headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ "learn.trials": 9 }) })).status, 200);
  assert.equal((await api("estop", { method: "POST" })).status, 200);
  await page.reload();
  await until("the selector on safe", async () => (await page.inputValue("#mode-select")) === "safe");
  await until("the patched default", async () => (await page.inputValue("#trials")) === "9");
  await page.click("#fault-reset");
  await until("idle after the reset", async () => (await page.inputValue("#mode-select")) === "idle");
  assert.deepEqual(consoleErrors, []);
});

test("the heat map shows the Q values the API returns", async () => {
  await page.click("#q-refresh");
  const q = await (await api("q")).json();
  await until("the heat map of this Q version", async () =>
    Number(await page.locator("#heatmap").getAttribute("data-version")) === q.version);
  for (let s = 0; s < q.states; s += 1) {
    for (let a = 0; a < q.actions; a += 1) {
      const cell = page.locator(`#heatmap td[data-state='${s}'][data-action='${a}']`);
      assert.equal(Number(await cell.getAttribute("data-value")), q.values[s][a]);
      // A pair never tried shows no value: its 0 is where Q starts, not something learned.
      assert.equal(await cell.innerText(), q.visits[s][a] > 0 ? q.values[s][a].toFixed(0) : "–");
    }
  }
  await shoot("q");
});

test("a network uploaded through the page is what the API then serves", async () => {
  const net = {
    format: "qbeam-mlp-1", inputs: ["position_m"], output: "angle_rad", hidden_units: 2,
    activation: "tanh", input_ranges: [[0, 0.4]], output_range: [-0.3, 0.3],
    w1: [[0.75], [-1.25]], b1: [0.5, 0.125], w2: [0.25, -0.5], b2: 0.0625,
  };
  const file = join(dir, "uploaded-network.json");
  writeFileSync(file, JSON.stringify(net));
  await page.setInputFiles("#network-upload", file);
  await until("the upload message", async () => /Uploaded uploaded-network\.json/.test(await page.locator("#network-status").innerText()));
  // Two arbitrary hidden units balance nothing: the page says what the daemon's gate found.
  assert.match(await page.locator("#network-status").innerText(), /Failed the gate \(settled from \d of 6 starts\)/);
  const served = await (await api("network")).json();
  assert.deepEqual(served, JSON.parse(readFileSync(file, "utf8")));
  await shoot("policy");
});

test("the step responses of every controller, with their metrics", async () => {
  await page.click("#evaluate");
  await until("the metrics table", async () => (await page.locator("#metrics th").count()) >= 5);
  const headers = await page.locator("#metrics th").allInnerTexts();
  for (const name of ["tabular", "network", "pid", "lqr"]) assert.ok(headers.includes(name), headers.join());
  // The ball's own band beside the readings': the baselines hold it from the default start.
  const ballRow = await page.locator("#metrics tr", { hasText: "ball settled in the tight band" }).locator("td").allInnerTexts();
  assert.equal(ballRow.length, headers.length);
  const lqrCell = ballRow[headers.indexOf("lqr")];
  assert.match(lqrCell, /^\d+\.\d\d$/, ballRow.join("|"));
  // The six starts the gate tests from, one row each, a cell per controller.
  await until("the table of starts", async () => (await page.locator("#starts tr").count()) === 7);
  const first = await page.locator("#starts tr").nth(1).locator("td").allInnerTexts();
  assert.equal(first[0], "2");
  assert.equal(first.length, 1 + headers.length - 1);
  await shoot("steps");
});

test("the emergency stop latches safe and the banner resets it", async () => {
  await page.click("#estop");
  await page.waitForSelector("#fault:not([hidden])");
  assert.equal((await (await api("status")).json()).mode, "safe");
  await page.screenshot({ path: join(output, "dashboard-fault.png") });
  const tablet = await browser.newPage({ viewport: { width: 768, height: 1024 } });
  await tablet.goto(base + "/");
  await tablet.waitForSelector("#fault:not([hidden])");
  assert.ok(await tablet.locator("#estop").isVisible());
  await tablet.screenshot({ path: join(output, "dashboard-tablet.png"), fullPage: true });
  await tablet.close();
  await page.click("#fault-reset");
  await page.waitForSelector("#fault[hidden]", { state: "attached" });
  assert.equal((await (await api("status")).json()).mode, "idle");
  assert.deepEqual(consoleErrors, []);
});

test("a page from another origin cannot reset the latched e-stop", async () => {
  // A "simple" cross-site request, which a browser sends from any page without asking: the
  // daemon refuses it before any handler runs, and the e-stop stays latched.
  await api("estop", { method: "POST" });
  const forbiddenBefore = await forbiddenCount();
  const attacker = createServer((req, res) => {
    res.writeHead(200, { "Content-Type": "text/html" });
    res.end(`<!doctype html><title>waiting</title><script>
      fetch(${JSON.stringify(base + "/api/v1/fault/reset")}, { method: "POST", mode: "no-cors",
        headers: { "Content-Type": "text/plain" }, body: "" })
        .finally(() => { document.title = "sent"; });
    </script>`);
  });
  await new Promise((r) => attacker.listen(0, "127.0.0.1", r));
  const evil = await browser.newPage();
  try {
    await evil.goto(`http://127.0.0.1:${attacker.address().port}/`);
    await until("the page's request", async () => (await evil.title()) === "sent");
  } finally {
    await evil.close();
    attacker.close();
  }
  assert.equal(await forbiddenCount(), forbiddenBefore + 1, "the request reached the daemon");
  assert.equal((await (await api("status")).json()).mode, "safe");
  await api("fault/reset", { method: "POST" });  // no Origin (a script): allowed
  assert.equal((await (await api("status")).json()).mode, "idle");
});

async function forbiddenCount() {
  const text = await (await fetch(`${base}/metrics`)).text();
  const m = text.match(/^qbeam_http_requests_total\{code="403"\} (\d+)/m);
  return m ? Number(m[1]) : 0;
}
