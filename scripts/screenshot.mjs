// Opens the Rerun web viewer in headless Chromium and saves screenshots.
// Usage: node scripts/screenshot.mjs URL WAIT_MS OUT.png [OUT2.png X,Y,W,H ...]
// The first picture is the whole window; each further one a clip of it
// (pixels of the 1600 x 1000 window), taken at the same moment.
import { createRequire } from "module";
const require = createRequire(process.env.PLAYWRIGHT_DIR + "/package.json");
const { chromium } = require("playwright-core");

const [url, waitMs, out, ...clips] = process.argv.slice(2);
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
// Software rendering ingests a recording slowly: the wait is long.
await page.waitForTimeout(Number(waitMs));
await page.screenshot({ path: out });
console.log("saved", out);
for (let i = 0; i + 1 < clips.length; i += 2) {
  const [x, y, width, height] = clips[i + 1].split(",").map(Number);
  await page.screenshot({ path: clips[i], clip: { x, y, width, height } });
  console.log("saved", clips[i]);
}
await browser.close();
