// Opens the Rerun web viewer in headless Chromium and saves a screenshot.
// Usage: node scripts/screenshot.mjs URL OUT.png [WAIT_MS]
import { createRequire } from "module";
const require = createRequire(process.env.PLAYWRIGHT_DIR + "/package.json");
const { chromium } = require("playwright-core");

const [url, out, waitMs = "20000"] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: [
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-features=WebGPU",
    "--no-sandbox", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run", "--disable-quic",
  ],
});
const page = await browser.newPage({ viewport: { width: 1600, height: 1000 } });
page.on("console", (m) => { if (m.type() === "error") console.error("viewer:", m.text()); });
await page.goto(url);
await page.waitForTimeout(Number(waitMs));
await page.screenshot({ path: out });
await browser.close();
console.log("saved", out);
