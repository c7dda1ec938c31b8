// The robot dashboard (`appl ros teach --dashboard ADDR`) in real headless Chromium, driven by
// playwright-core: load the page of a running robot session, see the robot mode (read-only,
// no teaching control anywhere), the scan drawn around the robot on the canvas, and the panels
// filled from the frames (θ applied, label counts, learner, state).
//
//   node e2e/dashboard.mjs http://127.0.0.1:PORT/     [CHROMIUM=/usr/bin/chromium]
// (crates/appl/tests/ros_dashboard.rs runs it against `appl ros sim` + `appl ros teach`.)
import { launch } from "./browser.mjs";
import assert from "node:assert/strict";

const url = process.argv[2];
if (!url) throw new Error("usage: node e2e/dashboard.mjs URL");
const step = (s) => console.log(`e2e: ${s}`);

const browser = await launch();
let failed = false;
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 860 } });
  page.on("pageerror", (e) => { failed = true; console.error("page error:", e.message); });
  const sent = [];
  page.on("websocket", (ws) => ws.on("framesent", (f) => sent.push(f.payload)));
  await page.goto(url);
  await page.waitForFunction(() => window.applTeach.robot && window.applTeach.cur && window.applTeach.cur.scan.length === 720, null, { timeout: 20000 });
  step("page connected in robot mode, a frame with 720 beams");

  // No control that would do nothing: none of the teaching page's, in the DOM or on screen.
  for (const id of ["start", "pause", "next", "save", "deploy", "good", "bad", "speed", "mode", "controls", "predictions"]) {
    assert.equal(await page.locator(`#${id}`).count(), 0, `#${id} is offered on the dashboard`);
  }
  assert.equal(await page.locator("button:visible, select:visible, input:visible").count(), 0, "a visible control");
  assert.match(await page.textContent("#role"), /read-only/);
  // Keys the teaching page takes send nothing here.
  for (const k of ["Space", "b", "g", "n", "d", "s", "+"]) await page.keyboard.press(k);
  await page.waitForTimeout(500);
  assert.deepEqual(sent, [], "the dashboard sent something");
  step("no teaching controls; keys send nothing");

  // The scan is drawn: the canvas has the returns' red, and the page drew them.
  await page.waitForFunction(() => window.applTeach.drawn.frames > 5 && window.applTeach.drawn.beams > 100, null, { timeout: 10000 });
  const red = await page.evaluate(() => {
    const c = document.getElementById("canvas");
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let n = 0;
    // The returns' red (#d62728), anti-aliased against the background at their edges.
    for (let i = 0; i < d.length; i += 4) if (d[i] > 150 && d[i + 1] < 110 && d[i + 2] < 110) n++;
    return n;
  });
  const beams = await page.evaluate(() => window.applTeach.drawn.beams);
  assert.ok(red > 200, `only ${red} scan pixels on the canvas`);
  step(`scan drawn: ${beams} returns, ${red} pixels`);

  // The panels follow the frames.
  const f = await page.evaluate(() => window.applTeach.cur);
  assert.ok(f.applied, "a θ has been applied");
  const rows = await page.locator("#theta tr").count();
  assert.ok(rows >= 8, `${rows} θ rows`);
  const first = await page.textContent("#theta tr:first-child");
  assert.match(first, /max_vel_x/);
  assert.match(await page.textContent("#set-name"), new RegExp(f.applied.set_name));
  const counts = await page.textContent("#robot-labels");
  assert.match(counts, new RegExp(`${f.labels.good}\\s*good`));
  assert.match(counts, new RegExp(`${f.labels.bad}\\s*bad`));
  assert.match(await page.textContent("#robot-state"), new RegExp(f.state));
  assert.match(await page.textContent("#robot-learner"), /labelled samples/);
  if (f.state === "paused") assert.ok((await page.textContent("#overlay-text")).includes(f.reason), "the pause's reason is shown");
  assert.ok(await page.locator("#timeline").isVisible());
  step(`panels: ${f.applied.set_name}, ${f.labels.good} good / ${f.labels.bad} bad, ${f.state}`);
  if (process.env.APPL_SCREENSHOTS) await page.screenshot({ path: `${process.env.APPL_SCREENSHOTS}/ros-dashboard.png` });
  assert.ok(!failed, "no errors in the page");
  step("dashboard passed");
} finally {
  await browser.close();
}
