// Loads formation_view's page in headless Chromium (Debian's, through
// puppeteer-core) and samples what it drew: each robot's pose and the pixel it
// was drawn at, the colour of the canvas there, the charts' points and the
// frames received. It may start before the view: it loads the page once the
// view answers, and samples while the page is connected (a run that ends takes
// the view with it; the page's reconnect attempts after that are not errors).
// Usage: node page_check.js URL ROBOTS SAMPLES OUT.json SCREENSHOT.png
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
    const log = (text) => out.console.push({ wall: Date.now(), text });
    page.on("console", (m) => log(m.text()));
    page.on("pageerror", (e) => log("pageerror: " + e.message));
    await page.setViewport({ width: 1400, height: 950 });
    for (let tries = 0;; tries++) {
      try {
        await page.goto(url, { waitUntil: "load" });
        break;
      } catch (e) {
        if (tries >= 300) throw e;  // 60 s without the view
        await new Promise((r) => setTimeout(r, 200));
      }
    }
    await page.waitForFunction((n) => window.formationView && window.formationView.robots.length >= n,
                               { timeout: 60000 }, robots);
    for (let i = 0; i < samples; i++) {
      if (!(await page.evaluate(() => window.formationView.connected))) {
        out.disconnectedAt = i;
        break;
      }
      const s = await page.evaluate(() => {
        const v = window.formationView;
        const cv = document.getElementById("world");
        const g = cv.getContext("2d");
        const drawn = v.robots.map((r) => {
          const p = g.getImageData(Math.round(r.px), Math.round(r.py), 1, 1).data;
          return Object.assign({}, r, { rgba: [p[0], p[1], p[2], p[3]] });
        });
        return { wall: Date.now(), frames: v.frames, chartPoints: v.chartPoints, lastChartTime: v.lastChartTime,
                 view: v.view, robots: drawn, leaderInput: v.leaderInput, plannedPoints: v.plannedPoints,
                 dom: [...document.querySelectorAll("#robots li")].map((li) => Object.assign({}, li.dataset)),
                 processes: document.querySelectorAll("#health tbody tr").length };
      });
      out.samples.push(s);
      await new Promise((r) => setTimeout(r, 1000));
    }
    await page.screenshot({ path: shotPath });
    out.closedAt = await page.evaluate(() => window.formationView.closedAt);
  } finally {
    for (const c of out.console) c.afterDisconnect = out.closedAt != null && c.wall >= out.closedAt;
    fs.writeFileSync(outPath, JSON.stringify(out, null, 1));
    await browser.close();
  }
})().catch((e) => { console.error(e); process.exit(1); });
