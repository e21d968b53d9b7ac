// What the browser tests share: the binaries, the real qbeamd started on the simulated plant, and
// Debian's Chromium through playwright-core.
import assert from "node:assert/strict";
import { spawn } from "node:child_process";
import { mkdirSync, mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { createServer } from "node:net";
import { join, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
export const qbeamd = process.env.QBEAMD;
export const chromiumPath = process.env.CHROMIUM || "/usr/bin/chromium";
export const output = process.env.QBEAM_TEST_OUTPUT || join(here, "..", "..", "build", "test-output");
export const webDir = process.env.QBEAM_WEB_DIR || join(here, "..", "..", "build", "release", "web", "dist");
assert.ok(qbeamd, "set QBEAMD to the qbeamd binary");
mkdirSync(output, { recursive: true });

/// A free loopback port (for a daemon that must come back on the same one).
export async function freePort() {
  return new Promise((resolve, reject) => {
    const server = createServer();
    server.listen(0, "127.0.0.1", () => {
      const { port } = server.address();
      server.close(() => resolve(port));
    });
    server.on("error", reject);
  });
}

/// `qbeamd serve` with the dashboard; resolves once its API answers, with the child and its base
/// URL. `port` 0: any free one.
export async function startDaemon(args, port = 0) {
  // One round of a session's trials (learn.until=trials) unless a test's own --set says otherwise.
  const daemon = spawn(qbeamd, ["serve", "--http", `127.0.0.1:${port}`, "--web-dir", webDir,
    "--set", "learn.until=trials", ...args],
    { stdio: ["ignore", "ignore", "pipe"] });
  let log = "";
  const base = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`qbeamd did not start: ${log}`)), 15000);
    daemon.stderr.on("data", (chunk) => {
      log += chunk;
      const m = log.match(/API and dashboard on (http:\/\/127\.0\.0\.1:\d+)\//);
      if (m) { clearTimeout(timer); resolve(m[1]); }
    });
    daemon.on("exit", (code) => { clearTimeout(timer); reject(new Error(`qbeamd exited ${code}: ${log}`)); });
  });
  return { daemon, base, log: () => log };
}

/// Stops a daemon with SIGTERM and waits for it.
export async function stopDaemon(daemon) {
  if (daemon.exitCode !== null || daemon.signalCode !== null) return;
  const exited = new Promise((r) => daemon.once("exit", r));
  daemon.kill("SIGTERM");
  await exited;
}

export async function launchBrowser() {
  return chromium.launch({
    executablePath: chromiumPath,
    args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
      "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  });
}

/// Polls `fn` until it returns something truthy; throws naming `what` after `timeoutMs`.
export async function until(what, fn, timeoutMs = 30000) {
  const deadline = Date.now() + timeoutMs;
  let lastValue;
  while (Date.now() < deadline) {
    lastValue = await fn();
    if (lastValue) return lastValue;
    await new Promise((r) => setTimeout(r, 100));
  }
  throw new Error(`timed out waiting for ${what} (last: ${JSON.stringify(lastValue)})`);
}

/// A daemon on a fresh state directory and a page of its dashboard: what most browser tests
/// start from. `close()` ends all three.
export async function openDashboard(args, viewport = { width: 1280, height: 900 }) {
  const dir = mkdtempSync(join(tmpdir(), "qbeam-web-"));
  const current = await startDaemon(["--state-dir", join(dir, "state"), ...args]);
  const browser = await launchBrowser();
  const page = await browser.newPage({ viewport });
  await page.goto(current.base + "/");
  const api = async (path, init) => fetch(`${current.base}/api/v1/${path}`, init);
  const close = async () => {
    await browser.close();
    await stopDaemon(current.daemon);
    rmSync(dir, { recursive: true, force: true });
  };
  return { dir, daemon: current.daemon, base: current.base, browser, page, api, close };
}

/// A JSON request to the daemon's API that must succeed; resolves with its parsed body.
export async function postJson(base, path, body, method = "POST") {
  const res = await fetch(`${base}/api/v1/${path}`, {
    method, headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  });
  const text = await res.text();
  assert.ok(res.ok, `${method} ${path}: ${res.status} ${text}`);
  return text ? JSON.parse(text) : null;
}
