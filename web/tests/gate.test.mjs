// The gate on the page: a session whose controllers fail it leaves LQR holding the ball, the
// control panel says why, and picking the failed network asks before it drives.
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { join } from "node:path";
import { output, openDashboard, postJson, until } from "./support.mjs";

let dash;
let page;

before(async () => {
  dash = await openDashboard(["--sim-speed", "200", "--set", "serve.start_mode=idle"]);
  ({ page } = dash);
});

after(async () => { if (dash) await dash.close(); });

test("a controller that failed the gate is named and drives only when the person says so", async () => {
  // One trial of 20 iterations learns too little to bring the ball in from every start.
  await postJson(dash.base, "trials", { trials: 1, max_iterations: 20, seed: 3 });
  await page.waitForSelector("#gate[data-verdict='fallback']");
  assert.match(await page.locator("#gate").innerText(), /network was not switched to; lqr holds the ball/);
  await until("the mode badge on lqr", async () => (await page.locator("#mode").getAttribute("data-mode")) === "lqr");
  await page.locator("#panel-control").screenshot({ path: join(output, "dashboard-gate.png") });

  const asked = [];
  page.once("dialog", (dialog) => { asked.push(dialog.message()); dialog.dismiss(); });
  await page.selectOption("#mode-select", "network");
  await page.click("#mode-apply");
  await until("the question", async () => asked.length === 1);
  assert.match(asked[0], /failed the gate/);
  assert.doesNotMatch(asked[0], /accept_failed_gate/);  // the page's words: "confirm to drive…"
  assert.match(asked[0], /confirm to drive with it anyway/);
  await until("the refusal shown", async () => /failed the gate/.test(await page.locator("#error").innerText()));
  assert.equal(await page.locator("#mode").getAttribute("data-mode"), "lqr");

  page.once("dialog", (dialog) => { asked.push(dialog.message()); dialog.accept(); });
  await page.selectOption("#mode-select", "network");
  await page.click("#mode-apply");
  await until("the network driving", async () => (await page.locator("#mode").getAttribute("data-mode")) === "network");
});
