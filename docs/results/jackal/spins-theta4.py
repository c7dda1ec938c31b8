#!/usr/bin/env python3
"""What θ4's in-place spins with the Jackal physics are doing (issue 22): 20 of its spin failures,
drawn with a fixed seed from pieces/theta4, are replayed with `--trace` (each replay must give the
published time), and for each run's last 30 s this prints how far the true pose strays from its
mean, how many turns it makes, how often the turning direction reverses (a reversal means the
stuck flags were cleared), and the largest |v| commanded.

    APPL=target/release/appl python3 docs/results/jackal/spins-theta4.py > docs/results/jackal/spins-theta4.txt
"""
import glob, json, math, os, random, subprocess, tempfile

appl = os.environ.get("APPL", "target/release/appl")
here = os.path.dirname(os.path.abspath(__file__))
spins = []
for piece in sorted(glob.glob(os.path.join(here, "pieces/theta4/*.jsonl"))):
    spins += [r for r in map(json.loads, open(piece)) if r.get("failure") == "spin"]
random.seed(1)
with tempfile.TemporaryDirectory() as tmp:
    for r in random.sample(spins, 20):
        trace = os.path.join(tmp, "trace.json")
        out = subprocess.run([appl, "run", "--world", r["world"], "--params", "theta4", "--first-run", str(r["run"]),
                              "--runs", "1", "--seed", "0", "--json", "--physics", "jackal", "--trace", trace],
                             capture_output=True, text=True, check=True).stdout
        assert json.loads(out.splitlines()[0])["time_s"] == r["time_s"], (r["world"], r["run"])
        samples = json.load(open(trace))["samples"]
        last = [p for p in samples if p["t"] >= samples[-1]["t"] - 30]
        mx, my = (sum(p[k] for p in last) / len(last) for k in ("x", "y"))
        spread = max(math.hypot(p["x"] - mx, p["y"] - my) for p in last)
        turns = sum(abs(p["w"]) * 0.05 for p in last) / (2 * math.pi)
        signs = [1 if p["w"] > 0.05 else -1 for p in last if abs(p["w"]) > 0.05]
        reversals = sum(a != b for a, b in zip(signs, signs[1:]))
        vmax = max(abs(p["v"]) for p in last)
        print(f"{r['world']} run {r['run']}: within {spread:.3f} m of its mean, {turns:.1f} turns, "
              f"{reversals} reversals, max |v| {vmax:.2f} m/s", flush=True)
