// Builds the dashboard into the directory given (the CMake build passes <build>/web/dist): its
// sources and the charting library from node_modules, so that the page needs nothing from the
// internet. Run by the CMake build (target `web`).
import { cpSync, mkdirSync, rmSync, existsSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
if (process.argv.length < 3) {
  console.error("usage: node web/build.mjs OUTPUT_DIR (the CMake build passes build/<preset>/web/dist)");
  process.exit(2);
}
const dist = resolve(process.argv[2]);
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
console.log(`dashboard built in ${dist}`);
