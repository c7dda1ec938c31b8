// End-to-end test of `appl teach` in real headless Chromium (Debian's package), driven by
// playwright-core: open the page, see the robot move, press the bad key, check that the server
// logged negative feedback for that tick and the model's prediction for that set changed,
// press a (mocked) gamepad's B, hide the page and check the robot paused, then deploy.
//
//   APPL_BIN=target/release/appl node e2e/teach.mjs     [CHROMIUM=/usr/bin/chromium] [APPL_SCREENSHOTS=docs]
import { launch } from "./browser.mjs";
import { spawn } from "node:child_process";
import { mkdtempSync, readFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, resolve } from "node:path";
import assert from "node:assert/strict";

const bin = resolve(process.env.APPL_BIN || "target/release/appl");
const shots = process.env.APPL_SCREENSHOTS;
const dir = mkdtempSync(join(tmpdir(), "appl-e2e-"));
const step = (s) => console.log(`e2e: ${s}`);

const server = spawn(bin, ["teach", "--port", "0", "--out", dir, "--speed", "2", "--seed", "3"], { stdio: ["ignore", "pipe", "inherit"] });
const url = await new Promise((ok, fail) => {
  let out = "";
  server.stdout.on("data", (d) => {
    out += d;
    const m = out.match(/open (http:\/\/\S+)/);
    if (m) ok(m[1]);
  });
  server.on("exit", (code) => fail(new Error(`appl teach exited with ${code}: ${out}`)));
  setTimeout(() => fail(new Error(`appl teach printed no URL: ${out}`)), 20000);
});
step(`server at ${url}, session in ${dir}`);

const log = () => readFileSync(join(dir, "session.jsonl"), "utf8").trim().split("\n").map((l) => JSON.parse(l));
const browser = await launch();
let failed = false;
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 860 } });
  page.on("pageerror", (e) => { failed = true; console.error("page error:", e.message); });
  // A mock Xbox pad: the page reads it through the Gamepad API like a real one.
  await page.addInitScript(() => {
    const pad = { index: 0, id: "Mock Xbox controller (STANDARD GAMEPAD)", mapping: "standard", connected: true, timestamp: 0, axes: [0, 0, 0, 0],
      buttons: Array.from({ length: 17 }, () => ({ pressed: false, touched: false, value: 0 })) };
    window.__pad = pad;
    navigator.getGamepads = () => [pad, null, null, null];
    window.__connectPad = () => { const e = new Event("gamepadconnected"); e.gamepad = pad; window.dispatchEvent(e); };
  });
  await page.goto(url);
  await page.waitForFunction(() => window.applTeach.role === "teacher" && window.applTeach.cur);
  step("page connected as the teacher");

  await page.keyboard.press("Space");
  const p0 = await page.evaluate(() => window.applTeach.cur.pose);
  await page.waitForFunction((p) => { const q = window.applTeach.cur.pose; return Math.hypot(q[0] - p[0], q[1] - p[1]) > 0.3; }, p0, { timeout: 20000 });
  step("the robot moves");
  // Let the learner warm up on a few labels (silence = good) before judging.
  await page.waitForFunction(() => window.applTeach.cur.samples >= 10, null, { timeout: 20000 });
  if (shots) await page.screenshot({ path: join(shots, "teach.png") });

  await page.keyboard.press("b");
  await page.waitForFunction(() => window.applTeach.acks.length >= 1, null, { timeout: 5000 });
  const ack = await page.evaluate(() => window.applTeach.acks[0]);
  assert.equal(ack.value, "bad");
  assert.ok(ack.counted);
  step(`bad key acknowledged for tick ${ack.tick} (window ${ack.window})`);
  const label = await page.waitForFunction((w) => window.applTeach.labels.find((l) => l.window === w), ack.window, { timeout: 10000 }).then((h) => h.jsonValue());
  assert.equal(label.value, "bad");
  assert.ok(label.tick_start < ack.tick && ack.tick <= label.tick_end, "the label covers the pressed tick");
  const entries = log();
  const press = entries.find((l) => l.kind === "feedback" && l.tick === ack.tick);
  assert.ok(press, "the server logged the press");
  assert.equal(press.value, "bad");
  assert.equal(press.source, "key");
  assert.ok(entries.some((l) => l.kind === "label" && l.window === ack.window && l.value === "bad"), "the server logged a bad label for that window");
  // The model learns from it: its P(good) for that moment and set moves.
  const changed = await page.waitForFunction((w) => {
    const l = window.applTeach.cur.last_label;
    return l && l.window === w && Math.abs(l.predicted_now - l.predicted_then) > 1e-3 ? l : null;
  }, ack.window, { timeout: 15000 }).then((h) => h.jsonValue());
  assert.equal(changed.set_name, label.set_name);
  step(`model's P(good) for ${changed.set_name} there: ${changed.predicted_then.toFixed(3)} → ${changed.predicted_now.toFixed(3)}`);

  // A gamepad press counts like a key.
  await page.evaluate(() => window.__connectPad());
  await page.evaluate(() => { window.__pad.buttons[1].pressed = true; window.__pad.buttons[1].value = 1; });
  await page.waitForFunction(() => window.applTeach.acks.length >= 2, null, { timeout: 5000 });
  await page.evaluate(() => { window.__pad.buttons[1].pressed = false; window.__pad.buttons[1].value = 0; });
  const padAck = await page.evaluate(() => window.applTeach.acks[1]);
  assert.equal(padAck.value, "bad");
  await new Promise((r) => setTimeout(r, 200));
  assert.ok(log().some((l) => l.kind === "feedback" && l.tick === padAck.tick && l.source === "gamepad"), "the gamepad press is logged");
  step(`gamepad B acknowledged for tick ${padAck.tick}`);

  // Hide the page: the robot pauses, says why, and stays put.
  await page.evaluate(() => {
    Object.defineProperty(document, "visibilityState", { configurable: true, get: () => "hidden" });
    Object.defineProperty(document, "hidden", { configurable: true, get: () => true });
    document.dispatchEvent(new Event("visibilitychange"));
  });
  await page.waitForFunction(() => window.applTeach.state === "paused" && window.applTeach.reason === "the page is hidden", null, { timeout: 5000 });
  await new Promise((r) => setTimeout(r, 300)); // the frame sent with the pause
  const t1 = await page.evaluate(() => window.applTeach.cur.tick);
  await new Promise((r) => setTimeout(r, 1000));
  const t2 = await page.evaluate(() => window.applTeach.cur.tick);
  assert.equal(t2, t1, "no simulation while hidden");
  assert.match(await page.textContent("#overlay-text"), /the page is hidden/);
  assert.ok(log().some((l) => l.kind === "event" && l.what === "pause" && l.reason === "the page is hidden"));
  step("hidden page paused the robot");

  // Visible again: deploy at 4× and read the comparison.
  await page.evaluate(() => {
    Object.defineProperty(document, "visibilityState", { configurable: true, get: () => "visible" });
    Object.defineProperty(document, "hidden", { configurable: true, get: () => false });
    document.dispatchEvent(new Event("visibilitychange"));
  });
  await page.selectOption("#speed", "4");
  await page.waitForTimeout(300);
  await page.keyboard.press("d");
  await page.waitForFunction(() => window.applTeach.state === "deploy_learned", null, { timeout: 5000 });
  await page.waitForFunction(() => window.applTeach.deploys.length >= 1, null, { timeout: 120000 });
  const d = await page.evaluate(() => window.applTeach.deploys[0]);
  assert.ok(d.learned.time_s > 0 && d.default.time_s > 0);
  assert.match(await page.textContent("#deploy-result"), /Default DWA/);
  step(`deployed: learned ${d.learned.outcome} ${d.learned.time_s.toFixed(1)} s vs Default ${d.default.outcome} ${d.default.time_s.toFixed(1)} s`);
  if (shots) await page.screenshot({ path: join(shots, "teach-deploy.png") });
  assert.ok(!failed, "no errors in the page");
  step("passed");
} finally {
  await browser.close();
  server.kill();
}
