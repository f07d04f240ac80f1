// Opens an `aokit report` page from the file system in headless Chromium (Debian's package,
// driven by playwright-core) and checks what a reader would see: Table 1 with a row per method,
// every table of results.json drawn, every image and plot loaded, no script errors.
// Usage: node .ci/check-report.mjs REPORT_DIR [SCREENSHOT.png]
import { createRequire } from "node:module";
import { readFileSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath, pathToFileURL } from "node:url";

const require = createRequire(join(dirname(fileURLToPath(import.meta.url)), "node", "package.json"));
const { chromium } = require("playwright-core");

const dir = resolve(process.argv[2]);
const results = JSON.parse(readFileSync(join(dir, "results.json"), "utf8"));
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
const failures = [];
try {
  const page = await browser.newPage();
  page.on("pageerror", (e) => failures.push(`page error: ${e.message}`));
  await page.goto(pathToFileURL(join(dir, "index.html")).href, { waitUntil: "load" });
  const seen = await page.evaluate(() => {
    const imgs = [...document.images];
    return {
      table1Rows: document.querySelectorAll("#table1 tr").length - 1,
      table1Methods: [...document.querySelectorAll("#table1 tr td:first-child")].map((td) => td.textContent),
      sections: [...document.querySelectorAll("section[id]")].map((s) => s.id),
      images: imgs.length,
      broken: imgs.filter((i) => !i.complete || i.naturalWidth === 0).map((i) => i.getAttribute("src")),
      rowTables: document.querySelectorAll("table.rows").length,
    };
  });
  const methods = results.table1.map((r) => r.method);
  if (seen.table1Rows !== methods.length) failures.push(`Table 1 shows ${seen.table1Rows} rows, results.json has ${methods.length}`);
  for (const m of methods) if (!seen.table1Methods.includes(m)) failures.push(`Table 1 lacks ${m}`);
  for (const t of results.tables) if (!seen.sections.includes(t.id)) failures.push(`no section for table ${t.id}`);
  if (seen.rowTables !== results.tables.length) failures.push(`${seen.rowTables} result tables drawn, ${results.tables.length} in results.json`);
  const expected = results.tables.reduce((n, t) => n + (t.images ? 1 : 0) + t.rows.filter((r) => r.images).length * 2 + 1, 0) + results.sweep_plots.length;
  if (seen.images !== expected) failures.push(`${seen.images} images on the page, ${expected} expected from results.json`);
  for (const b of seen.broken) failures.push(`image did not load: ${b}`);
  if (process.argv[3]) await page.screenshot({ path: process.argv[3], fullPage: false });
  console.log(`report page: Table 1 with ${seen.table1Rows} methods, ${seen.sections.length} sections, ${seen.images} images and plots loaded`);
} finally {
  await browser.close();
}
if (failures.length) {
  for (const f of failures) console.log(`  ${f}`);
  process.exit(1);
}
