// Commissioning from the dashboard, in real headless Chromium against the real qbeamd: on the
// emulated Uno (the real StandardFirmata on simavr, a ball and beam behind it, the ball at the
// 40 cm end stop where calibration leaves it) the panel's button hands the rig over and follows
// step 1 line by line as qbeamd commission prints it, and Stop ends it and the daemon serves the
// rig again, idle, on the same port; on the simulated plant the panel says why it cannot.
// The whole commissioning through the API is tests/api/commission_test.cpp's.
import { test, after } from "node:test";
import assert from "node:assert/strict";
import { spawn } from "node:child_process";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { freePort, openDashboard, startDaemon, stopDaemon, launchBrowser, until } from "./support.mjs";

const uno = process.env.QBEAM_UNO;
const firmware = process.env.QBEAM_UNO_FIRMWARE;
const cleanups = [];
after(async () => { for (const c of cleanups.reverse()) await c(); });

test("on the simulated plant the panel says commissioning needs the rig, and its button is off", async () => {
  const d = await openDashboard(["--set", "serve.start_mode=idle"]);
  cleanups.push(d.close);
  await until("the panel's first state", async () =>
    (await d.page.locator("#commission-state").innerText()).includes("needs the rig"));
  assert.match(await d.page.locator("#commission-state").innerText(),
    /Commissioning needs the rig: this daemon runs the simulated plant/);
  assert.ok(await d.page.locator("#commission-start").isDisabled());
});

test("on the emulated Uno the button hands the rig over, the panel follows step 1, and Stop serves it again idle",
  { skip: !(uno && firmware) && "the emulated Uno is not built (simavr)" }, async () => {
  const dir = mkdtempSync(join(tmpdir(), "qbeam-web-commission-"));
  cleanups.push(async () => rmSync(dir, { recursive: true, force: true }));
  const link = join(dir, "arduino");
  const board = spawn(uno, ["--firmware", firmware, "--link", link, "--ball-cm", "40"],
    { stdio: ["ignore", "pipe", "pipe"] });
  cleanups.push(async () => { board.kill("SIGTERM"); });
  await new Promise((resolve, reject) => {
    board.stdout.once("data", resolve);
    board.once("exit", (code) => reject(new Error(`qbeam-uno exited ${code}`)));
  });
  const port = await freePort();
  const current = await startDaemon(["--plant", "firmata", "--serial", link,
    "--state-dir", join(dir, "state"), "--set", "serve.start_mode=idle"], port);
  cleanups.push(async () => stopDaemon(current.daemon));
  const status = async () => {
    try { return await (await fetch(`${current.base}/api/v1/status`)).json(); } catch { return null; }
  };
  await until("the rig's link", async () => (await status())?.plant_ready, 30000);
  const browser = await launchBrowser();
  cleanups.push(async () => browser.close());
  const page = await browser.newPage({ viewport: { width: 1280, height: 1600 } });
  await page.goto(current.base + "/");
  const panel = async () => page.locator("#commission-state").getAttribute("data-state");
  await until("the button on", async () => !(await page.locator("#commission-start").isDisabled()));
  await page.fill("#commission-hold", "10");
  await page.click("#commission-start");

  await until("step 1 under way", async () => (await panel()) === "running" &&
    (await page.locator("#commission-steps li[data-step='identify']").getAttribute("data-state")) === "running");
  assert.equal(await page.locator("#now").getAttribute("data-state"), "commissioning");
  assert.match(await page.locator("#now-text").innerText(), /Commissioning the rig: step 1 of 4/);
  assert.ok(await page.locator("#commission-start").isDisabled(), "one at a time");
  assert.ok(await page.locator("#now-learn").isHidden(), "nothing else drives the rig meanwhile");
  // What qbeam commission prints, as it prints it: the LQR brings the ball from the end stop.
  await until("the excitation's line", async () =>
    (await page.locator("#commission-lines").innerText()).includes("excitation: the LQR brings the ball to rest at the middle"), 60000);
  const handedOver = await status();
  assert.equal(handedOver.plant_ready, false, "the loop does not run while the rig is handed over");
  assert.equal(handedOver.commissioning.state, "running");
  const refused = await fetch(`${current.base}/api/v1/mode`, {
    method: "PUT", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ mode: "lqr" }),
  });
  assert.equal(refused.status, 409);
  assert.equal((await refused.json()).error.code, "commissioning");

  await page.click("#commission-stop");
  await until("stopped", async () => (await panel()) === "stopped", 60000);
  assert.match(await page.locator("#commission-state").innerText(),
    /^Stopped by POST \/api\/v1\/commissioning\/stop; the beam is level and the earlier commissioning, if any, is unchanged\.$/);
  assert.equal(await page.locator("#commission-steps li[data-step='identify']").getAttribute("data-state"), "stopped");
  // Served again on the same port, idle, with the rig's link up.
  const served = await until("the rig served again", async () => {
    const s = await status();
    return s && s.plant_ready && s.commissioning.state === "stopped" ? s : null;
  }, 30000);
  assert.equal(served.mode, "idle");
  assert.match(current.log(), /serving again, idle: the rig was not commissioned/);
  assert.ok(!(await page.locator("#commission-start").isDisabled()), "it may run again");
});
