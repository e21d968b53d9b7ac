// The quick start as a person sees it: the README's daemon (its defaults: learning the paper's
// 20 trials a round until a learned controller passes the gate) with the page open on a desktop
// and on a phone, at its start, during learning and at its end. The screenshots of the first
// screen go to test-output/screenshots/ (web/README.md shows them; web/screenshots/ holds the
// copies it links). At sim speed 100 instead of the README's 20, to keep the suite short: the
// page is the same but for the plant's "×100".
import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { mkdirSync } from "node:fs";
import { join } from "node:path";
import { launchBrowser, output, startDaemon, stopDaemon, until } from "./support.mjs";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";

const shots = join(output, "screenshots");
let dir;
let daemon;
let browser;
const pages = {};

before(async () => {
  mkdirSync(shots, { recursive: true });
  dir = mkdtempSync(join(tmpdir(), "qbeam-quickstart-"));
  // learn.until=gate and serve.start_mode=learn are the daemon's defaults; support.mjs sets
  // learn.until=trials for the other tests, so this one says the default again.
  daemon = await startDaemon(["--state-dir", join(dir, "state"), "--sim-speed", "100", "--set", "learn.until=gate"]);
  browser = await launchBrowser();
  for (const [name, viewport] of [["desktop", { width: 1280, height: 900 }], ["phone", { width: 390, height: 844 }]]) {
    pages[name] = await browser.newPage({ viewport });
    await pages[name].goto(daemon.base + "/");
  }
});

after(async () => {
  if (browser) await browser.close();
  if (daemon) await stopDaemon(daemon.daemon);
  if (dir) rmSync(dir, { recursive: true, force: true });
});

const now = async (page) => page.locator("#now-text").innerText();
async function shoot(when) {
  for (const [name, page] of Object.entries(pages)) {
    await page.screenshot({ path: join(shots, `quickstart-${when}-${name}.png`) });
  }
}

test("the quick start says at each moment what the rig does, and ends with a learned controller driving", async () => {
  const desktop = pages.desktop;
  // At its start: the first session learns the paper's trials.
  await until("learning on the line", async () => /^Learning: trial \d+ of 20/.test(await now(desktop)));
  await shoot("start");
  // During learning, a later round: the line says why learning goes on.
  const during = await until("a later round on the line", async () => {
    const text = await now(desktop);
    return /^Learning: round [2-9], trial \d+ of 20.*Earlier rounds' controllers failed the six-start test, so learning goes on\.$/.test(text) && text;
  }, 120000);
  assert.ok(during);
  // The gate's line under Control says the same: nothing fell back, learning goes on.
  await until("the gate's line for the round", async () =>
    (await desktop.locator("#gate").getAttribute("data-verdict")) === "goes_on");
  assert.match(await desktop.locator("#gate").innerText(), /Neither drives: learning goes on in round [2-9]\.$/);
  await shoot("learning");
  // At its end: the learned network drives (seed 1: after round 3), in one sentence.
  const done = await until("the end on the line", async () => {
    const text = await now(desktop);
    return text.startsWith("Done:") && (await desktop.locator("#mode").getAttribute("data-mode")) === "network" && text;
  }, 120000);
  assert.equal(done, "Done: Network drives after 3 rounds (60 trials): it passed the gate from every start.");
  await until("the phone's page at the end too", async () => (await now(pages.phone)) === done);
  assert.equal(await desktop.locator("#now-drive").isVisible(), false);  // nothing failed to drive
  await shoot("end");
});
