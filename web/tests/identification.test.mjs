// Identification from the dashboard, in real headless Chromium against the real qbeamd on the
// simulated plant: a record started from the page shows its progress, then the fitted table
// beside the simulation's own parameters and the profile to download; a stop says nothing was
// fitted.
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { output, startDaemon, stopDaemon, launchBrowser, until } from "./support.mjs";

let dir;
let current;
let browser;
let page;
const consoleErrors = [];
const state = async () => page.locator("#ident-state").getAttribute("data-state");

before(async () => {
  dir = mkdtempSync(join(tmpdir(), "qbeam-web-ident-"));
  // A plant unlike the declared defaults the fit of a simulated record starts from.
  current = await startDaemon(["--state-dir", join(dir, "state"), "--sim-speed", "30",
    "--set", "serve.start_mode=lqr", "--set", "plant.viscous_friction_per_s=2",
    "--set", "plant.servo_time_constant_s=0.07"]);
  browser = await launchBrowser();
  page = await browser.newPage({ viewport: { width: 1280, height: 1400 } });
  page.on("console", (msg) => { if (msg.type() === "error") consoleErrors.push(msg.text()); });
  page.on("pageerror", (error) => consoleErrors.push(String(error)));
  await page.goto(current.base + "/");
});

after(async () => {
  if (browser) await browser.close();
  if (current) await stopDaemon(current.daemon);
  rmSync(dir, { recursive: true, force: true });
});

test("an identification started from the page shows its progress, then the fitted table and the profile", async () => {
  await until("the page's first status", async () => (await state()) === "none");
  assert.ok(await page.locator("#ident-profile").isHidden(), "no profile before a fit");
  await page.fill("#ident-duration", "40");
  await page.click("#ident-start");
  // 40 s of plant time at sim speed 30: under 2 s of recording, then the fit.
  await until("the record or its fit under way", async () => ["recording", "fitting"].includes(await state()));
  assert.ok(await page.locator("#ident-start").isDisabled(), "one identification at a time");
  await until("the fit", async () => (await state()) === "completed", 120000);
  const text = await page.locator("#ident-state").innerText();
  assert.match(text, /Fitted 2000 periods: residual 0\.\d{3} cm, 0\.\d{3} cm on the part not fitted\. Saved in /);
  // The table is the API's result, row by row, with the simulation's truth beside each fit.
  const result = (await (await fetch(`${current.base}/api/v1/identification`)).json()).result;
  const fixed4 = (v) => (Number(v.toFixed(4)) === 0 ? (0).toFixed(4) : v.toFixed(4).replace("-", "−"));
  for (const p of result.parameters) {
    const cells = await page.locator(`#ident-table tr[data-key='${p.key}'] td`).allInnerTexts();
    assert.equal(cells.length, 5, `${p.key}: parameter, fitted, sigma, from, truth`);
    assert.equal(cells[1], fixed4(p.value), p.key);
    assert.equal(cells[2], p.excited ? fixed4(p.sigma) : "not excited", p.key);
    assert.equal(cells[4], fixed4(p.truth), p.key);
  }
  const viscous = result.parameters.find((p) => p.key === "plant.viscous_friction_per_s");
  assert.equal(viscous.truth, 2);
  assert.ok(Math.abs(viscous.value - 2) < 0.2, `viscous friction fitted ${viscous.value}`);
  // The profile link serves what the API's result holds.
  assert.ok(await page.locator("#ident-profile").isVisible());
  const href = await page.locator("#ident-profile").getAttribute("href");
  const profile = await (await fetch(new URL(href, current.base + "/"))).json();
  assert.deepEqual(profile, result.profile);
  await page.locator("#panel-identify").screenshot({ path: join(output, "dashboard-identify.png") });
  assert.deepEqual(consoleErrors, []);
});

test("a record stopped from the page says nothing was fitted and keeps the last result", async () => {
  await page.fill("#ident-duration", "3600");
  await page.click("#ident-start");
  await until("the stop button", async () => page.locator("#ident-stop").isVisible());
  await until("the mode badge", async () => (await page.locator("#mode").innerText()) === "identify");
  await page.click("#ident-stop");
  await until("stopped", async () => (await state()) === "stopped");
  assert.match(await page.locator("#ident-state").innerText(), /stopped after [\d.]+ s of 3600 s recorded; nothing fitted, the last result kept/);
  assert.ok(await page.locator("#ident-profile").isVisible(), "the last profile stays");
  assert.ok(await page.locator("#ident-stop").isHidden());
  assert.ok(!(await page.locator("#ident-start").isDisabled()));
  assert.deepEqual(consoleErrors, []);
});
