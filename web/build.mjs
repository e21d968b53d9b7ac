// Builds web/dist: the dashboard's sources and the charting library from node_modules, so that
// the page needs nothing from the internet. Run by the CMake build (target `web`).
import { cpSync, mkdirSync, rmSync, existsSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const dist = join(here, "dist");
const uplot = join(here, "node_modules", "uplot", "dist");
if (!existsSync(uplot)) {
  console.error("web/build.mjs: node_modules/uplot is missing; run npm ci in web/");
  process.exit(1);
}
rmSync(dist, { recursive: true, force: true });
mkdirSync(join(dist, "vendor"), { recursive: true });
cpSync(join(here, "src"), dist, { recursive: true });
cpSync(join(uplot, "uPlot.esm.js"), join(dist, "vendor", "uPlot.esm.js"));
cpSync(join(uplot, "uPlot.min.css"), join(dist, "vendor", "uPlot.min.css"));
console.log("web/dist built");
