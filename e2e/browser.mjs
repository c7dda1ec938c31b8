// Debian's Chromium, headless, as every e2e script starts it: $CHROMIUM or /usr/bin/chromium,
// no sandbox (CI runs as root), and nothing that reaches the network on its own.
import { chromium } from "playwright-core";

export const executablePath = process.env.CHROMIUM || "/usr/bin/chromium";

export function launch() {
  return chromium.launch({
    executablePath,
    args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  });
}
