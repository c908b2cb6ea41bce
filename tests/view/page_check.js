// Loads formation_view's page in headless Chromium (Debian's, through
// puppeteer-core) and samples what it drew: each robot's pose and the pixel it
// was drawn at, the colour of the canvas there, the charts' points and the
// frames received. Usage: node page_check.js URL ROBOTS SAMPLES OUT.json SCREENSHOT.png
"use strict";
const puppeteer = require("puppeteer-core");
const fs = require("fs");

const [url, robotsArg, samplesArg, outPath, shotPath] = process.argv.slice(2);
const robots = Number(robotsArg), samples = Number(samplesArg);

(async () => {
  const browser = await puppeteer.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: ["--no-sandbox", "--disable-gpu", "--window-size=1400,950"],
  });
  const out = { url, samples: [], console: [] };
  try {
    const page = await browser.newPage();
    page.on("console", (m) => out.console.push(m.text()));
    page.on("pageerror", (e) => out.console.push("pageerror: " + e.message));
    await page.setViewport({ width: 1400, height: 950 });
    await page.goto(url, { waitUntil: "load" });
    await page.waitForFunction((n) => window.formationView && window.formationView.robots.length >= n,
                               { timeout: 30000 }, robots);
    for (let i = 0; i < samples; i++) {
      const s = await page.evaluate(() => {
        const v = window.formationView;
        const cv = document.getElementById("world");
        const g = cv.getContext("2d");
        const drawn = v.robots.map((r) => {
          const p = g.getImageData(Math.round(r.px), Math.round(r.py), 1, 1).data;
          return Object.assign({}, r, { rgba: [p[0], p[1], p[2], p[3]] });
        });
        return { wall: Date.now(), frames: v.frames, chartPoints: v.chartPoints, lastChartTime: v.lastChartTime,
                 view: v.view, robots: drawn,
                 dom: [...document.querySelectorAll("#robots li")].map((li) => Object.assign({}, li.dataset)),
                 processes: document.querySelectorAll("#health tbody tr").length };
      });
      out.samples.push(s);
      await new Promise((r) => setTimeout(r, 1000));
    }
    await page.screenshot({ path: shotPath });
  } finally {
    fs.writeFileSync(outPath, JSON.stringify(out, null, 1));
    await browser.close();
  }
})().catch((e) => { console.error(e); process.exit(1); });
