// The live scope across a stalled and a restarted daemon: the header says "stale" while no sample
// comes, "reconnecting" while the daemon is gone, and the stream starts afresh (`event: restart`)
// when a new run of the daemon answers on the same port, rather than freezing on an id the new run
// has not reached.
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { output, freePort, startDaemon, stopDaemon, launchBrowser, until } from "./support.mjs";

let dir;
let port;
let browser;
let page;
let current;
const args = () => ["--state-dir", join(dir, "state"), "--sim-speed", "30", "--set", "serve.start_mode=pid"];
const samples = async () => Number(await page.locator("#scope").getAttribute("data-samples"));
const connection = async () => page.locator("#connection").getAttribute("data-state");

before(async () => {
  dir = mkdtempSync(join(tmpdir(), "qbeam-web-restart-"));
  port = await freePort();
  current = await startDaemon(args(), port);
  browser = await launchBrowser();
  page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  await page.goto(current.base + "/");
});

after(async () => {
  if (browser) await browser.close();
  if (current) await stopDaemon(current.daemon);
  rmSync(dir, { recursive: true, force: true });
});

test("a stalled daemon reads stale, not live", async () => {
  await until("live samples", async () => (await connection()) === "live" && (await samples()) > 20);
  current.daemon.kill("SIGSTOP");
  try {
    await until("stale", async () => (await connection()) === "stale");
    assert.match(await page.locator("#connection").innerText(), /stale: no sample for \d+ s/);
  } finally {
    current.daemon.kill("SIGCONT");
  }
  await until("live again", async () => (await connection()) === "live");
});

test("a daemon restarted under the page streams again, from its own first samples", async () => {
  await stopDaemon(current.daemon);
  await until("reconnecting", async () => (await connection()) === "reconnecting");
  // With the daemon gone the badge says so, and an e-stop that cannot get through says so loudly.
  await until("no contact", async () => (await page.locator("#mode").getAttribute("data-mode")) === "unknown");
  await page.click("#estop");
  const alarm = page.locator("#estop-failed");
  await until("the alarm", async () => /EMERGENCY STOP DID NOT REACH THE DAEMON/.test(await alarm.innerText()));
  await page.waitForTimeout(1500);
  assert.match(await alarm.innerText(), /DID NOT REACH/, "the polls do not hide it");
  const before = await samples();
  current = await startDaemon(args(), port);
  await until("the restart noticed", async () => /daemon restarted/.test(await page.locator("#connection").innerText()));
  await until("new samples", async () => (await samples()) > before + 20);
  // Another action that succeeds does not clear it (web/README.md): only an e-stop that gets
  // through, or a reset the person pressed.
  await page.selectOption("#mode-select", "idle");
  await page.click("#mode-apply");
  await until("idle applied", async () => (await page.locator("#mode").getAttribute("data-mode")) === "idle");
  await page.waitForTimeout(500);
  assert.ok(await alarm.isVisible(), "an Apply that succeeded cleared the e-stop's alarm");
  await page.click("#estop");
  await until("the alarm cleared", async () => alarm.isHidden());
  await page.click("#fault-reset");
  await until("idle", async () => (await page.locator("#mode").getAttribute("data-mode")) === "idle");
  await page.screenshot({ path: join(output, "dashboard-after-restart.png") });
});
