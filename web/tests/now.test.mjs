// What a person reads first, and what the page refuses: the status line under the header (what
// happens now with the time left, what came of it and what to do next), fields refused by their
// own labels instead of API words or a silent 0, the trajectory that follows the newest trial,
// what latched safe, the step response's setpoint and goal band, and the heat map's legend.
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { join } from "node:path";
import { output, openDashboard, postJson, until } from "./support.mjs";

let dash;
let page;

before(async () => {
  dash = await openDashboard(["--sim-speed", "50", "--set", "serve.start_mode=idle"]);
  ({ page } = dash);
});

after(async () => { if (dash) await dash.close(); });

const status = async () => (await dash.api("status")).json();
const nowText = async () => page.locator("#now-text").innerText();
const mode = async () => page.locator("#mode").getAttribute("data-mode");
const errorText = async () => ((await page.locator("#error").isVisible()) ? page.locator("#error").innerText() : "");

/// The e-stop's latch (or any other) reset, the mode back to idle: each test starts there.
async function idle() {
  if ((await status()).fault.latched) await postJson(dash.base, "fault/reset", {});
  if ((await status()).learning.active) await postJson(dash.base, "trials/stop", {});
  await postJson(dash.base, "mode", { mode: "idle" }, "PUT");
  await until("idle on the page", async () => (await mode()) === "idle");
}

test("the line under the header says what happens now, how long it takes, and what to do next", async () => {
  await idle();
  assert.match(await nowText(), /^Idle: the beam is held level/);
  // Learning: which trial, how many settled, and the time left once a trial has ended.
  await postJson(dash.base, "trials", { trials: 30, seed: 5 });
  const learning = await until("the time left on the line", async () => {
    const text = await nowText();
    return /^Learning: trial \d+ of 30, about \d+ (s|min) left; \d+ settled so far\.$/.test(text) && text;
  });
  assert.ok(learning);
  // It is on the first screen, under the header, on a desktop and on a phone.
  for (const viewport of [{ width: 1280, height: 900 }, { width: 390, height: 844 }]) {
    await page.setViewportSize(viewport);
    const box = await page.locator("#now").boundingBox();
    assert.ok(box && box.y + box.height < viewport.height / 3, `${JSON.stringify(viewport)}: ${JSON.stringify(box)}`);
  }
  await page.setViewportSize({ width: 1280, height: 900 });
  await postJson(dash.base, "trials/stop", {});
  // From a fresh Q, so that what the stopped session happened to learn does not decide the gate.
  assert.equal((await dash.api("q", { method: "DELETE" })).status, 200);

  // Done: two short trials fail the gate. The line gives the outcome in one sentence, reconciled
  // with the trials that settled, and the two things a person may do next.
  await postJson(dash.base, "trials", { trials: 2, max_iterations: 30, seed: 3 });
  const done = await until("the outcome on the line", async () => {
    const text = await nowText();
    return text.startsWith("Done:") && (await page.locator("#now-drive").isVisible()) && text;
  });
  assert.match(done, /^Done: Trials settle during learning, and the gate tests from six starts: network settled from \d of 6 starts.*, so lqr holds the ball/);
  assert.equal(await page.locator("#now").getAttribute("data-state"), "fallback");
  assert.equal(await page.locator("#now-learn").innerText(), "Learn again");
  assert.equal(await page.locator("#now-drive").innerText(), "Drive the network anyway");
  await page.locator("#top").screenshot({ path: join(output, "dashboard-now.png") });
  // Driving the failed network asks first, in the page's words.
  const asked = [];
  page.once("dialog", (dialog) => { asked.push(dialog.message()); dialog.accept(); });
  await page.click("#now-drive");
  await until("the network driving", async () => (await mode()) === "network");
  assert.match(asked[0], /failed the six-start test/);
  assert.doesNotMatch(asked[0], /accept_failed_gate/);
});

test("a field is refused by its label and range, never sent empty or as 0", async () => {
  await idle();
  // An empty manual angle does not drive 0°.
  await page.fill("#angle", "");
  await page.selectOption("#mode-select", "manual");
  await page.click("#mode-apply");
  await until("the refusal", async () => (await errorText()).startsWith("Angle"));
  assert.equal(await errorText(), "Angle, deg (manual): empty; enter a number from −20 to 20°.");
  assert.equal(await mode(), "idle");
  // An empty step-response start does not run from 0 cm.
  await page.fill("#eval-start", "");
  await page.click("#evaluate");
  await until("the refusal", async () => (await errorText()).startsWith("Start"));
  assert.equal(await errorText(), "Start, cm: empty; enter a number from 0 to 40 cm.");
  // The record's length in its own unit, not duration_s; a seed in the page's range.
  await page.fill("#ident-duration", "5");
  await page.click("#ident-start");
  await until("the refusal", async () => (await errorText()).startsWith("Record"));
  assert.equal(await errorText(), 'Record, s: "5" is not a number from 12 to 3600 s.');
  assert.equal((await status()).identification.state === "recording", false);
  await page.fill("#seed", "0");
  await page.click("#learn-start");
  await until("the refusal", async () => (await errorText()).startsWith("Seed"));
  assert.equal(await errorText(), 'Seed: "0" is not a whole number from 1 to 9007199254740991, or leave it empty.');
  assert.equal((await status()).learning.active, false);
  await page.fill("#seed", "");
  await page.fill("#angle", "0");
  await page.fill("#eval-start", "5");
  await page.fill("#ident-duration", "60");
});

test("the trajectory follows the newest trial until the person picks one", async () => {
  await idle();
  await postJson(dash.base, "trials", { trials: 12, max_iterations: 200, seed: 8 });
  const session = (await status()).learning.session.id;
  const id = (n) => `s${String(session).padStart(4, "0")}-t${String(n).padStart(4, "0")}`;
  const shown = async () => page.locator("#trajectory").getAttribute("data-trial");
  const listed = async () => page.locator("#trial-select option").evaluateAll((options) => options.map((o) => o.value));
  // Not trial 1 for the whole session: the newest trial, as trials end.
  await until("a later trial on the chart", async () => {
    const ids = await listed();
    return ids.length >= 2 && (await shown()) === ids[ids.length - 1];
  }, 60000);
  await page.selectOption("#trial-select", id(1));
  await until("the picked trial on the chart", async () => (await shown()) === id(1));
  await until("the session's end", async () => (await status()).learning.session.state === "completed", 60000);
  await until("twelve trials listed", async () => (await listed()).length === 12);
  assert.equal(await shown(), id(1));
});

test("safe picked as the mode says so; the emergency stop says it was the emergency stop", async () => {
  await idle();
  await page.selectOption("#mode-select", "safe");
  await page.click("#mode-apply");
  await until("the latch on the page", async () => (await page.locator("#fault").isVisible()));
  assert.equal(await page.locator("#fault-text").innerText(), "Safe mode latched by safe, picked as the mode: the beam is level.");
  assert.match(await nowText(), /^Safe: latched by safe, picked as the mode; the beam is level\./);
  assert.equal(await page.locator("#now").getAttribute("data-state"), "safe");
  await page.click("#fault-reset");
  await until("idle again", async () => (await mode()) === "idle");
  await page.click("#estop");
  await until("the e-stop's latch", async () => /emergency stop/.test(await page.locator("#fault-text").innerText()));
  assert.equal(await page.locator("#fault-text").innerText(), "Safe mode latched by the emergency stop: the beam is level.");
  await page.click("#fault-reset");
  // The page's reset is taken before the next test looks (it would reset a latch of its own).
  await until("the reset taken", async () => !(await status()).fault.latched);
});

test("the step response shows the setpoint and the goal band; the heat map has its legend", async () => {
  await idle();
  // The loop's overruns with the periods they are of.
  const overruns = await page.locator("#health tr", { hasText: "overruns" }).locator("td").nth(1).innerText();
  assert.match(overruns, /^\d+ of \d+ periods \(\d+\.\d\d %\) ended late$/);
  await page.click("#evaluate");
  await until("the chart", async () => (await page.locator("#steps-chart").getAttribute("data-setpoint")) === "20");
  const legend = await page.locator("#steps-chart .u-legend").innerText();
  assert.match(legend, /setpoint, cm/);
  assert.match(legend, /goal state/);
  assert.match(await page.locator("#q-legend").innerText(), /^Colours per row: .* the row's highest Q .* grey = never tried in that state/);
  await page.locator("#panel-steps").screenshot({ path: join(output, "dashboard-steps.png") });
});
