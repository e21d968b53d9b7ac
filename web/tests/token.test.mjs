// A daemon with a token, as a person meets it: the token field is there before any change is
// refused, the emergency stop works without it, and a wrong or empty token keeps the field open
// until the right one works.
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { output, startDaemon, stopDaemon, launchBrowser, until } from "./support.mjs";

const TOKEN = "bench-token-7";
let dir;
let daemon;
let base;
let browser;
let page;

before(async () => {
  dir = mkdtempSync(join(tmpdir(), "qbeam-web-token-"));
  process.env.QBEAM_API_TOKEN = TOKEN;  // this file's daemon only: node --test runs each file alone
  ({ daemon, base } = await startDaemon(["--state-dir", join(dir, "state"), "--sim-speed", "30",
    "--set", "serve.start_mode=pid"]));
  delete process.env.QBEAM_API_TOKEN;
  browser = await launchBrowser();
  page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
  await page.goto(base + "/");
});

after(async () => {
  if (browser) await browser.close();
  if (daemon) await stopDaemon(daemon);
  rmSync(dir, { recursive: true, force: true });
});

const mode = async () => (await (await fetch(`${base}/api/v1/status`)).json()).mode;

test("the token field is shown from the start, and the e-stop needs no token", async () => {
  await page.waitForSelector("#auth:not([hidden])");
  assert.match(await page.locator("#auth").innerText(), /every change but the emergency stop/);
  await until("pid", async () => (await mode()) === "pid");
  await page.click("#estop");
  await page.waitForSelector("#fault:not([hidden])");
  assert.equal(await mode(), "safe");
  assert.ok(await page.locator("#estop-failed").isHidden(), "the e-stop reached the daemon");
  await page.screenshot({ path: join(output, "dashboard-token.png") });
});

test("a reset needs the token; an empty or wrong one keeps the field open until the right one works", async () => {
  await page.click("#fault-reset");
  await until("the refusal", async () => /token/.test(await page.locator("#error").innerText()));
  // In the page's words, not the HTTP header's.
  assert.doesNotMatch(await page.locator("#error").innerText(), /Authorization|Bearer/);
  assert.match(await page.locator("#error").innerText(), /this change needs the daemon's token/);
  assert.equal(await mode(), "safe");
  // Empty: the field stays, and says what to do.
  await page.fill("#token", "");
  await page.click("#token-save");
  assert.ok(await page.locator("#auth").isVisible());
  assert.match(await page.locator("#auth-text").innerText(), /Enter the daemon's token/);
  // Wrong: tried on the next change, refused, and the field is back.
  await page.fill("#token", "not-the-token");
  await page.click("#token-save");
  await page.click("#fault-reset");
  await until("the field again", async () => page.locator("#auth").isVisible());
  assert.match(await page.locator("#auth-text").innerText(), /refused that token/);
  assert.equal(await mode(), "safe");
  // The right one: the reset is taken and the stale error goes.
  await page.fill("#token", TOKEN);
  await page.click("#token-save");
  assert.ok(await page.locator("#auth").isHidden());
  await page.click("#fault-reset");
  await until("idle", async () => (await mode()) === "idle");
  await until("no stale error", async () => page.locator("#error").isHidden());
  // A reload keeps the token (this browser's storage): no field.
  await page.reload();
  await page.waitForTimeout(1000);
  assert.ok(await page.locator("#auth").isHidden());
});
