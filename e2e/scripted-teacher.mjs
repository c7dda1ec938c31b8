// A scripted stand-in for a new user: opens `appl teach` in headless Chromium, teaches N trials
// in negative-only mode by pressing B (with a human reaction delay) whenever the robot crawls
// or stops, then deploys, and prints what happened. Not a test: a way to see a whole session.
//
//   node e2e/scripted-teacher.mjs URL [TRIALS=10] [SHOTS_DIR]
// with `appl teach --speed 2` (or any speed) already serving URL.
import { launch } from "./browser.mjs";
import { join } from "node:path";

const [url, trialsArg, shots] = process.argv.slice(2);
const trials = Number(trialsArg || 10);
const REACTION_MS = 400;   // a person's delay between seeing and pressing, at 1×
const SLOW = Number(process.env.SLOW || 0.35); // m/s: "it is crawling" (the top speed of the box is 2 m/s)

const browser = await launch();
const page = await browser.newPage({ viewport: { width: 1400, height: 860 } });
await page.goto(url);
await page.waitForFunction(() => window.applTeach.role === "teacher" && window.applTeach.cur);
const speed = await page.evaluate(() => window.applTeach.info.speed);
for (let t = 0; t < trials; t++) {
  await page.keyboard.press("Space");
  await page.waitForFunction(() => window.applTeach.state === "teaching", null, { timeout: 10000 });
  let lastPress = 0;
  let shot = !(shots && t === trials - 1);
  while (true) {
    const f = await page.evaluate(() => ({ state: window.applTeach.state, v: window.applTeach.cur.velocity[0], t: window.applTeach.cur.traversal_s }));
    if (f.state !== "teaching") break;
    if (!shot && f.t > 7) { shot = true; await page.screenshot({ path: join(shots, "teach.png") }); }
    const now = Date.now();
    if (f.t > 1 && f.v < SLOW && now - lastPress > 500 / speed) {
      lastPress = now;
      await page.waitForTimeout(REACTION_MS / speed);
      await page.keyboard.press("b");
    }
    await page.waitForTimeout(100 / speed);
  }
  const tr = await page.evaluate(() => window.applTeach.trials[window.applTeach.trials.length - 1]);
  console.log(`trial ${tr.trial}: ${tr.outcome} in ${tr.time_s.toFixed(1)} s, ${tr.good} good / ${tr.bad} bad labels`);
}
await page.keyboard.press("d");
await page.waitForFunction(() => window.applTeach.state === "deploy_learned", null, { timeout: 10000 });
if (shots) {
  await page.waitForTimeout(8000 / speed);
  await page.screenshot({ path: join(shots, "teach-deploy-live.png") });
}
await page.waitForFunction(() => window.applTeach.state === "between_trials", null, { timeout: 600000 });
const d = await page.evaluate(() => window.applTeach.deploys[window.applTeach.deploys.length - 1]);
console.log(`deploy after ${d.samples} labels: learned ${d.learned.outcome} ${d.learned.time_s.toFixed(1)} s, Default ${d.default.outcome} ${d.default.time_s.toFixed(1)} s`);
if (shots) await page.screenshot({ path: join(shots, "teach-deploy.png") });
await browser.close();
