#!/usr/bin/env python3
"""Frames usable and true errors of simulated sessions, standard tag layout
(docs/accuracy.md, "Sessions on the standard layout"): for each resolution,
scenario and seed, `vrparity synth` writes a session (and prints the true
rig), `vrparity replay --json` calibrates it. Run from the checkout after
`cargo build --release --bin vrparity`:  python3 scripts/measure-sessions.py
MIN_SAMPLES=30 calibrates on every frame (`replay --min-samples 30`) instead of
stopping at the precision targets after 10.
"""
import json, math, os, re, subprocess, sys, tempfile
BIN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "target", "release", "vrparity")
WORK = tempfile.mkdtemp(prefix="vrparity-sessions-")
rows = []
for res in ["640x480", "1280x720", "1920x1080"]:
    w, h = res.split("x")
    for sc in ["still", "sway", "pitched", "occluded"]:
        for seed in [1, 2, 3]:
            d = os.path.join(WORK, f"{sc}-{res}-{seed}")
            out = subprocess.run([BIN, "synth", "--scenario", sc, "--width", w, "--height", h,
                                  "--seed", str(seed), "--out", d], capture_output=True, text=True).stdout
            m = re.search(r"true rig\s+pos \(([-+\d.]+), ([-+\d.]+), ([-+\d.]+)\) m, yaw\s+([-+\d.]+)", out)
            tp = [float(m.group(i)) for i in (1, 2, 3)]; ty = float(m.group(4))
            extra = ["--min-samples", os.environ["MIN_SAMPLES"]] if os.environ.get("MIN_SAMPLES") else []
            r = subprocess.run([BIN, "replay", d, "--json"] + extra, capture_output=True, text=True)
            try:
                j = json.loads(r.stdout)
            except Exception:
                print(res, sc, seed, "replay failed:", r.stderr.strip()[:200]); sys.stdout.flush(); continue
            fr = j["frames"]
            if j.get("world_from_rig") is None:
                print(res, sc, seed, "no result", j.get("failure"), fr); continue
            p = j["world_from_rig"]["position"]; q = j["world_from_rig"]["rotation"]
            yaw = math.degrees(2 * math.atan2(q[1], q[3]))
            dy = (yaw - ty + 180) % 360 - 180
            dp = math.dist(p, tp) * 1000
            use = fr["usable"] / fr["frames"]
            rows.append((res, sc, use, dp, dy))
            print(f"{res} {sc} seed {seed}: usable {fr['usable']}/{fr['frames']} ({100*use:.0f} %), "
                  f"position error {dp:.2f} mm (truth to 0.1 mm), yaw error {dy:+.3f}° (truth to 0.001°), "
                  f"state {j['state']}, SE {j.get('position_std_error_mm')} mm {j.get('yaw_std_error_deg')} deg")
            sys.stdout.flush()
