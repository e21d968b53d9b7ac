// What the page says, where a person reads it: refusals named in the page's own controls, a failed
// upload named as the upload, banners a phone's wrapped header does not cover, heat-map rows
// labelled with the state they hold, and the trials of one session at a time.
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { writeFileSync } from "node:fs";
import { join } from "node:path";
import { output, openDashboard, postJson, until } from "./support.mjs";

let dash;
let page;

before(async () => {
  dash = await openDashboard(["--sim-speed", "400", "--set", "serve.start_mode=idle"]);
  ({ page } = dash);
});

after(async () => { if (dash) await dash.close(); });

const completed = async (id) => until(`session ${id} completed`, async () => {
  const s = await (await dash.api("status")).json();
  return s.learning.session && s.learning.session.id === id && s.learning.session.state === "completed"
    && s.learning.gate && s.mode === s.learning.gate.chosen;
});

test("the trials chart shows one session at a time, numbered as that session numbers them", async () => {
  await postJson(dash.base, "trials", { trials: 3, max_iterations: 30, seed: 4 });
  await completed(1);
  await postJson(dash.base, "trials", { trials: 2, max_iterations: 30, seed: 5 });
  await completed(2);
  // The newest session, trials 1 and 2 (not 4 and 5 of a count across sessions). The page may
  // have polled while session 2 was still running (a CI run caught it showing session 2 with 0
  // trials), so both are awaited: the page's next poll shows the completed session.
  await until("session 2 and its two trials on the chart", async () =>
    (await page.locator("#trials-chart").getAttribute("data-session")) === "2"
    && (await page.locator("#trials-chart").getAttribute("data-trials")) === "2");
  assert.deepEqual(await page.locator("#trial-select option").allInnerTexts(),
    ["trial 1 (max_iterations, 30)", "trial 2 (max_iterations, 30)"]);
  assert.equal((await page.locator("#session-select option").allInnerTexts()).length, 2);
  // The person picks session 1: its three trials, and it stays picked while the page polls.
  await page.selectOption("#session-select", "1");
  await until("session 1 on the chart", async () =>
    (await page.locator("#trials-chart").getAttribute("data-trials")) === "3");
  assert.equal(await page.locator("#trials-chart").getAttribute("data-session"), "1");
  assert.match((await page.locator("#trial-select option").allInnerTexts()).join(), /^trial 1 .*trial 3 /);
  await page.locator("#panel-learning").screenshot({ path: join(output, "dashboard-sessions.png") });
});

test("a failed upload says it was the upload, and the line under the picker says so too", async () => {
  const good = join(dash.dir, "good-network.json");
  writeFileSync(good, await (await dash.api("network")).text());
  await page.setInputFiles("#network-upload", good);
  await until("the good upload", async () => /Uploaded good-network\.json/.test(await page.locator("#network-status").innerText()));
  const broken = join(dash.dir, "broken-network.json");
  writeFileSync(broken, JSON.stringify({ format: "qbeam-mlp-1", hidden_units: 2 }));
  await page.setInputFiles("#network-upload", broken);
  await until("the refusal under the picker", async () =>
    (await page.locator("#network-status").getAttribute("data-outcome")) === "refused");
  const line = await page.locator("#network-status").innerText();
  assert.match(line, /^Upload of broken-network\.json refused: .+\. The network that was installed is unchanged\.$/);
  assert.doesNotMatch(line, /good-network/);
  assert.match(await page.locator("#error").innerText(), /^Upload of broken-network\.json refused: /);
});

test("a refusal names the page's controls, not API paths", async () => {
  await postJson(dash.base, "estop", {});
  await page.waitForSelector("#fault:not([hidden])");
  await page.selectOption("#mode-select", "idle");
  await page.click("#mode-apply");
  // The upload refused by the test before may still be on show: wait for this refusal's own text.
  await until("the refusal of the mode", async () => !(await page.locator("#error").isHidden())
    && !/^Upload of /.test(await page.locator("#error").innerText()));
  const text = await page.locator("#error").innerText();
  assert.match(text, /press Reset in the safe-mode banner/);
  assert.doesNotMatch(text, /\/api\/v1\//);
});

test("at phone width the banners stay below the wrapped header when the page is scrolled", async () => {
  const phone = await dash.browser.newPage({ viewport: { width: 390, height: 760 } });
  await phone.goto(dash.base + "/");
  await phone.waitForSelector("#fault:not([hidden])");  // latched by the test before
  await phone.mouse.wheel(0, 3000);
  await until("the page scrolled", async () => (await phone.evaluate(() => window.scrollY)) > 1000);
  const header = await phone.locator("header").boundingBox();
  const banner = await phone.locator("#fault").boundingBox();
  assert.ok(header.height > 60, `the header wraps at 390 px (${header.height} px high)`);
  assert.ok(banner.y >= header.y + header.height - 1, `banner at ${banner.y}, header ends at ${header.y + header.height}`);
  // What a person sees at the banner's centre is the banner, not the header or a panel.
  const seen = await phone.evaluate(({ x, y }) => document.elementFromPoint(x, y)?.closest("#fault") !== null,
    { x: banner.x + 20, y: banner.y + banner.height / 2 });
  assert.ok(seen, "the banner is covered");
  await phone.screenshot({ path: join(output, "dashboard-phone-scrolled.png") });
  await phone.close();
  await postJson(dash.base, "fault/reset", {});
});

test("the fine preset's heat map labels each row with its position and velocity bins", async () => {
  const fine = await openDashboard(["--preset", "fine", "--sim-speed", "10", "--set", "serve.start_mode=idle"]);
  try {
    await until("the heat map", async () => (await fine.page.locator("#heatmap tr").count()) === 616);
    // State 442 is position level 29 (28.3-29.3 cm of 41 levels on 40 cm) and velocity level
    // 7 of 15 (-1 to 1 cm/s): position-major, as the daemon counts.
    const row = fine.page.locator("#heatmap td[data-state='442'][data-action='0']").locator("xpath=..");
    assert.equal(await row.locator("th").innerText(), "28.3 to 29.3 cm, −1 to 1 cm/s");
    const heads = await fine.page.locator("#heatmap tr").first().locator("th").allInnerTexts();
    assert.ok(heads.includes("0.0°"), heads.join());
    assert.ok(!heads.some((h) => /-0\.0|−0\.0/.test(h)), heads.join());
    const labels = await fine.page.locator("#heatmap th[data-position]").allInnerTexts();
    assert.ok(labels.every((l) => /^\d+\.\d to \d+\.\d cm, −?\d+ to −?\d+ cm\/s$/.test(l)), labels.slice(0, 3).join());
    // The position × velocity maps, as the command line draws them: one cell per state, the
    // visited ones those the API counts, each with its legend; the policy chart says it is the
    // slice at rest, on the preset's ±6° axis.
    const policy = await (await fine.api("policy")).json();
    const visited = String(policy.states.filter((s) => s.visits > 0).length);
    await until("the maps", async () => (await fine.page.locator("#map-angle").getAttribute("data-cells")) === "615");
    assert.equal(await fine.page.locator("#map-angle").getAttribute("data-visited"), visited);
    assert.equal(await fine.page.locator("#map-visits").getAttribute("data-cells"), "615");
    assert.match(await fine.page.locator("#map-angle-legend").innerText(), /−6\.0° · +level · +6\.0°/);
    assert.match(await fine.page.locator("#map-visits-legend").innerText(), /\(log scale\)/);
    assert.match(await fine.page.locator("#policy-note").innerText(), /^The tabular policy at rest: the states through 0 cm\/s/);
    await fine.page.locator("#panel-q").screenshot({ path: join(output, "dashboard-fine-q.png") });
  } finally {
    await fine.close();
  }
});

test("manual placement asks for the ball on the page and Continue starts the trial", async () => {
  const manual = await openDashboard(["--sim-speed", "50", "--set", "serve.start_mode=idle",
    "--set", "learn.placement=manual"]);
  try {
    const p = manual.page;
    assert.equal(await p.locator("#learn-continue").isHidden(), true);
    await postJson(manual.base, "trials", { trials: 1, max_iterations: 30, seed: 6 });
    await until("the request for the ball", async () =>
      (await p.locator("#placement").getAttribute("data-state")) === "waiting_for_person");
    const s = await (await manual.api("status")).json();
    const at = s.learning.placement.target_cm.toFixed(1);
    assert.equal(await p.locator("#placement").innerText(),
      `put the ball at ${at} cm, then press Continue under Learning to start trial 1.`);
    assert.equal(await p.locator("#learn-continue").isVisible(), true);
    await p.click("#learn-continue");
    await until("the session completed", async () => {
      const st = await (await manual.api("status")).json();
      return st.learning.session && st.learning.session.state === "completed";
    });
    await until("the request gone", async () => await p.locator("#placement").isHidden());
    assert.equal(await p.locator("#learn-continue").isHidden(), true);
  } finally {
    await manual.close();
  }
});
