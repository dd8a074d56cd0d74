#!/usr/bin/env python3
"""Regenerates docs/benchmarks.md: every benchmark fovea has, run now on this machine, with
each figure's target beside it.

    scripts/benchmarks.py                 # builds (release), runs everything (~15 min on 2 cores)
    scripts/benchmarks.py --ttff          # also README command 1 on a fresh clone (+10-25 min)
    scripts/benchmarks.py --skip-build --seconds 10 --out /tmp/bench.md
    scripts/benchmarks.py --from-json     # the page again from docs/benchmarks.json, no runs
    CARGO_TARGET_DIR=DIR scripts/benchmarks.py   # binaries built (or to build) in DIR

What it runs, in order (each tool's own output is kept in target/benchmarks/):
  fovea-bench-transport                    transport by frame size (iceoryx2 vs Unix socket)
  cargo bench -p fovea_shm --bench loan    the capture path's own CPU time per frame, by size
  cargo bench -p fovea_scene --bench render  the scene renderer: per pixel, Scene::render, Renderer
  fovead --config C + fovea stat --json    daemon CPU, RSS, rates, latency, control delay per
                                           configuration (default, low-latency, learned, 200 MP)
  fovea-bench-runtime                      detector and ROI encoder, tract vs onnxruntime;
                                           control delay of the default detector
  scripts/time-to-first-frame.sh (--ttff)  fresh clone to fovead's first stats line

The time to first frame takes long and needs a fresh clone, so without --ttff the last
measured value is taken from docs/benchmarks.json (with its date and commit). The raw
numbers of every run go to docs/benchmarks.json. Only the standard library is used.
"""

import argparse
import datetime
import json
import os
import platform
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REL = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release"
LOGS = ROOT / "target" / "benchmarks"
# (label, file, whether issue 17's 2-frame control-delay target applies: it names the
# profiles of the 480x288 detector and its 256x160 fine-tune; the 200 MP profile plans on a
# script and the small-objects profile runs the stride-4 detector)
CONFIGS = [
    ("default", "configs/default.toml", True),
    ("low-latency", "configs/low-latency.toml", True),
    ("learned", "configs/learned.toml", True),
    ("200 MP", "configs/sensor-200mp.toml", False),
    ("small objects", "configs/small-objects.toml", False),
]
DELAY_TARGET_CONFIGS = {c for _, c, target in CONFIGS if target}
CLK_TCK = os.sysconf("SC_CLK_TCK")


def say(msg):
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def run(cmd, name, timeout=3600, **kw):
    """Runs `cmd`, keeps its output in target/benchmarks/NAME.log, returns stdout."""
    say(f"{name}: {' '.join(map(str, cmd))}")
    t0 = time.monotonic()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout, **kw)
    (LOGS / f"{name}.log").write_text(p.stdout + "\n--- stderr ---\n" + p.stderr)
    if p.returncode != 0:
        sys.exit(f"{name} failed (exit {p.returncode}); its output: {LOGS / (name + '.log')}\n"
                 + p.stderr[-2000:])
    say(f"{name}: done in {time.monotonic() - t0:.0f} s")
    return p.stdout


def md_tables(text):
    """Every markdown table in `text` as a list of dicts keyed by its header cells."""
    tables, lines = [], text.splitlines()
    i = 0
    while i + 1 < len(lines):
        if lines[i].startswith("|") and re.match(r"^\|[\s:|-]+\|$", lines[i + 1].strip()):
            head = [c.strip() for c in lines[i].strip().strip("|").split("|")]
            rows, j = [], i + 2
            while j < len(lines) and lines[j].startswith("|"):
                cells = [c.strip() for c in lines[j].strip().strip("|").split("|")]
                rows.append(dict(zip(head, cells)))
                j += 1
            tables.append({"header": head, "rows": rows, "text": "\n".join(lines[i:j])})
            i = j
        else:
            i += 1
    return tables


def num(cell):
    m = re.search(r"-?[0-9]+(\.[0-9]+)?", cell or "")
    return float(m.group(0)) if m else None


# ---------------------------------------------------------------- transport


def transport():
    out = run([REL / "fovea-bench-transport"], "transport")
    rows = []
    for line in out.splitlines():
        pair = r"\s*\|\s*([0-9.]+)\s+([0-9.]+)"
        m = re.match(r"^\s*([0-9.]+ ?[KMG]i?B)" + pair * 4 + r"\s*\|\s*([0-9.]+)x\s+([0-9.]+)x",
                     line)
        if m:
            v = [float(x) for x in m.groups()[1:]]
            rows.append({"size": m.group(1), "handoff_p50": v[0], "handoff_p99": v[1],
                         "polled_p50": v[2], "polled_p99": v[3],
                         "written_p50": v[4], "written_p99": v[5], "socket_p50": v[6],
                         "socket_p99": v[7], "ratio_p50": v[8], "ratio_p99": v[9]})
    if not rows:
        sys.exit("fovea-bench-transport printed no rows")
    return {"rows": rows, "header": out.splitlines()[0]}


def loans():
    out = run(["cargo", "bench", "--locked", "-p", "fovea_shm", "--bench", "loan"], "loan")
    rows = []
    for line in out.splitlines():
        cells = [c.split() for c in line.split("|")]
        if len(cells) == 7 and cells[0] and re.match(r"^[0-9.]+$", (cells[1] or ["x"])[0]):
            try:
                u, z = [float(x) for x in cells[1]], [float(x) for x in cells[2]]
                rows.append({"size": " ".join(cells[0]), "loan": u[0], "send": u[1], "own": u[2],
                             "zeroed_loan": z[0], "zeroed_own": z[2],
                             "write": float(cells[3][0]), "send_unwritten": float(cells[4][0]),
                             "warm_own": float(cells[5][0]),
                             "after_private_own": float(cells[6][0])})
            except (ValueError, IndexError):
                continue
    if not rows:
        sys.exit("the loan bench printed no rows")
    return {"rows": rows}


# ---------------------------------------------------------------- renderer


def renderer():
    out = run(["cargo", "bench", "--locked", "-p", "fovea_scene", "--bench", "render", "--",
               "--frames", "20"], "render")
    t = md_tables(out)
    if not t:
        sys.exit("the render bench printed no table")
    return {"text": t[0]["text"], "rows": t[0]["rows"]}


# ---------------------------------------------------------------- daemon


def proc_cpu_s(pid):
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


def proc_status(pid, key):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024  # kB -> MiB
    return None


def log_of(kind, label):
    """The kept output of one daemon row (`kind`: daemon or stat)."""
    return LOGS / f"{kind}-{label.replace(' ', '')}.log"


def daemon_measured(label, config, seconds):
    """`daemon`, run once more when fovea stat's window was cut; fails the second time."""
    for attempt in (1, 2):
        got = daemon(label, config, seconds)
        if got is not None:
            return got
        say(f"daemon {label}: fovea stat printed more than one report (a presence change cut "
            f"its window; see {log_of('stat', label)})"
            + ("; running it again" if attempt == 1 else ""))
    sys.exit(f"daemon {label}: fovea stat's window was cut twice")


def daemon(label, config, seconds):
    cfg = tomllib.loads((ROOT / config).read_text())
    camera = cfg.get("camera", {}).get("name", "mock0")
    log = open(log_of("daemon", label), "w")
    say(f"daemon {label}: fovead --config {config} for {seconds} s")
    p = subprocess.Popen([REL / "fovead", "--config", config], cwd=ROOT, stdout=log,
                         stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while "streaming |" not in Path(log.name).read_text():
            if p.poll() is not None or time.monotonic() > deadline:
                sys.exit(f"fovead {config} did not stream; see {log.name}")
            time.sleep(0.5)
        time.sleep(3)  # past the first frames and the models' warm-up
        cpu0, t0 = proc_cpu_s(p.pid), time.monotonic()
        stat = subprocess.run([REL / "fovea", "stat", "--camera", camera, "--json",
                               "--duration", str(seconds), "--interval", str(seconds)],
                              cwd=ROOT, capture_output=True, text=True, timeout=seconds + 60)
        cpu1, t1 = proc_cpu_s(p.pid), time.monotonic()
        rss, hwm = proc_status(p.pid, "VmRSS"), proc_status(p.pid, "VmHWM")
    finally:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
        log.close()
    log_of("stat", label).write_text(stat.stdout + "\n--- stderr ---\n" + stat.stderr)
    reports = [json.loads(x) for x in stat.stdout.splitlines() if x.startswith("{")]
    if not reports:
        sys.exit(f"fovea stat printed nothing for {config}: {stat.stderr[-500:]}")
    if len(reports) > 1:
        # fovea stat reports at once when the daemon's presence changes, which starts a new
        # window: the last report then covers only the end of the run. Not a measurement.
        # (On 2026-12-24 one run reported FFoV 35.9 fps and ROI 0.0 with 1205 frames in all,
        # as a last window of about 0.08 s with 3 FFoV frames would; stat's output was not
        # kept then, so this cause is likely, not shown.)
        return None
    r = reports[-1]
    streams = {s["stream"]: s for s in r["streams"]}
    d = r.get("daemon") or {}
    roi = streams.get("roi", {})
    cfg_fps = cfg.get("sensor", {}).get("fps", 30.0)
    return {
        "config": config, "camera": camera, "seconds": round(t1 - t0, 1),
        "cpu_percent": 100 * (cpu1 - cpu0) / (t1 - t0), "rss_mib": rss, "peak_rss_mib": hwm,
        "sensor_fps": cfg_fps,
        "ffov_fps": streams.get("ffov", {}).get("fps"), "roi_fps": roi.get("fps"),
        "client_drops": sum(s.get("drops", 0) for s in r["streams"]),
        "frames": sum(s.get("frames", 0) for s in r["streams"]),
        "sensor_dropped_total": d.get("dropped"),
        "publish_p50_ms": d.get("publish_latency_p50_ms"),
        "publish_p99_ms": d.get("publish_latency_p99_ms"),
        "detector_p50_ms": d.get("detector_p50_ms"),
        "control_delay_p50": roi.get("control_delay_p50_frames"),
        "control_delay_max": roi.get("control_delay_max_frames"),
    }


# ---------------------------------------------------------------- runtime


def runtime():
    out = run([REL / "fovea-bench-runtime"], "runtime", timeout=5400)
    tables = md_tables(out)
    det, enc, delay = [], [], []
    for t in tables:
        for row in t["rows"]:
            comp = row.get("component", "")
            ratio = num(row.get("tract / onnxruntime"))
            if "detector" in comp and ratio is not None:
                det.append({"component": comp, "threads": num(row.get("threads")),
                            "tract_ms": num(row.get("tract ms")),
                            "ort_ms": num(row.get("onnxruntime ms")), "ratio": ratio})
            elif ("MobileNet" in comp or "encoder" in comp) and ratio is not None:
                enc.append({"component": comp, "threads": num(row.get("threads")),
                            "tract_ms": num(row.get("tract ms")),
                            "ort_ms": num(row.get("onnxruntime ms")), "ratio": ratio})
        if "median frames" in t["header"]:
            for row in t["rows"]:
                delay.append({k: row[k] for k in row})
    return {"text": out, "detector": det, "encoder": enc, "control_delay": delay}


# ---------------------------------------------------------------- time to first frame


def ttff():
    out = run([ROOT / "scripts" / "time-to-first-frame.sh"], "ttff", timeout=4 * 3600)
    m = re.search(r"time_to_first_frame_s=([0-9]+)", out)
    if not m:
        sys.exit("time-to-first-frame.sh printed no time")
    return {"seconds": int(m.group(1)), "date": datetime.date.today().isoformat(),
            "commit": git_rev()}


def git_rev():
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip()


# ---------------------------------------------------------------- the page


def f1(x, spec=".1f"):
    return format(x, spec) if isinstance(x, (int, float)) else "–"


def verdict(ok):
    return "met" if ok else "**not met**"


def page(res, prev_ttff):
    m = res["machine"]
    tr, rd, dm, rt = res["transport"], res["render"], res["daemon"], res["runtime"]
    L = []
    w = L.append
    w("# Benchmarks")
    w("")
    w(f"Generated by `scripts/benchmarks.py` on {res['date']} at commit {res['commit']}: "
      f"{m['cpus']} CPUs ({m['cpu']}), {m['kernel']}, release build. This is a shared, noisy VM: "
      "read medians, compare figures of one run, rerun on your target. Timed assertions are never "
      "part of the tests. The raw numbers are in `docs/benchmarks.json`; each tool's output in "
      "`target/benchmarks/`. Earlier hand-made measurements and their discussion: "
      "`docs/benchmarks-history.md`.")
    if res.get("cpu_check_ms"):
        a, b = res["cpu_check_ms"]
        w("")
        steal = res.get("steal_percent")
        stolen = "" if steal is None else (
            f" The hypervisor ran something else for {steal} % of the vCPUs' time during the run "
            "(steal time, `/proc/stat`).")
        w(f"How fast the machine was: one fixed piece of Python work on one core (`cpu_check`, "
          f"best of 5) took {a} ms at the start of this run and {b} ms at its end; compare "
          f"pages by it.{stolen}")
    w("")
    # ---- targets
    rows = []
    small = tr["rows"][0]
    upto24 = [r for r in tr["rows"] if not r["size"].startswith("36")]
    worst = max(r["handoff_p50"] for r in upto24)
    r24 = next((r for r in tr["rows"] if r["size"].startswith("24")), None)
    rows.append(("transport: iceoryx2 p50 at every size up to 24 MiB within 1.5× of 64 KiB",
                 "≤ 1.5×", f"{worst / small['handoff_p50']:.2f}× ({worst:.1f} / "
                 f"{small['handoff_p50']:.1f} µs)", worst <= 1.5 * small["handoff_p50"]))
    p99 = max(r["handoff_p99"] for r in upto24)
    rows.append(("transport: iceoryx2 p99, every size up to 24 MiB, receiver sleeping on the "
                 "frame event (`next`, as fovea's clients wait)", "≤ 100 µs", f"{p99:.1f} µs",
                 p99 <= 100))
    polled = max(r["polled_p99"] for r in upto24)
    rows.append(("transport: iceoryx2 p99, every size up to 24 MiB, receiver polling "
                 "(`next_polling`, a core spinning)", "≤ 100 µs", f"{polled:.1f} µs (p50 "
                 f"{min(r['polled_p50'] for r in upto24):.1f}–"
                 f"{max(r['polled_p50'] for r in upto24):.1f} µs)", polled <= 100))
    if r24:
        rows.append(("transport: Unix socket / iceoryx2 at 24 MiB (p50)", "≥ 200×",
                     f"{r24['ratio_p50']:.0f}×", r24["ratio_p50"] >= 200))
        # The same socket figure over the polled hand-off: the transport without the kernel's
        # wake-up of a sleeping receiver (the socket's receiver sleeps in `read`, which at
        # this size is a small part of its two copies).
        if r24["polled_p50"] > 0:
            polled_ratio = r24["socket_p50"] / r24["polled_p50"]
            rows.append(("transport: Unix socket / iceoryx2 polled at 24 MiB (p50; the "
                         "socket's receiver sleeps in `read`)", "≥ 200×",
                         f"{polled_ratio:.0f}× ({r24['socket_p50']:.0f} / "
                         f"{r24['polled_p50']:.1f} µs)", polled_ratio >= 200))
    lo = res["loan"]["rows"]
    span = f"{lo[0]['size']} … {lo[-1]['size']}"
    if all("warm_own" in r for r in lo):
        warm = [r["warm_own"] for r in lo]
        rows.append((f"capture path: loan + send, back to back (the calls alone, caches warm), "
                     f"{span} (flat: within 1.5× of the 64 KiB value)", "≤ 1.5×",
                     f"{max(warm) / warm[0]:.2f}× ({min(warm):.1f}–{max(warm):.1f} µs)",
                     max(warm) / warm[0] <= 1.5))
    unwritten = [r["loan"] + r["send_unwritten"] for r in lo]
    rows.append((f"capture path: loan + send of a loan nobody wrote, frames 2 ms apart, {span} "
                 f"(flat as in item 3)", "≤ 1.5×", f"{max(unwritten) / unwritten[0]:.2f}× "
                 f"({min(unwritten):.1f}–{max(unwritten):.1f} µs)",
                 max(unwritten) / unwritten[0] <= 1.5))
    own = [r["own"] for r in lo]
    flat = max(own) / own[0]
    control = ""
    if all("after_private_own" in r for r in lo):
        ap = [r["after_private_own"] for r in lo]
        control = (f"; after as many bytes written to private memory instead: "
                   f"{min(ap):.1f}–{max(ap):.1f} µs")
    rows.append((f"capture path: loan + send of a frame the driver wrote, {span} (flat as in "
                 f"item 3)", "≤ 1.5×", f"{flat:.2f}× ({min(own):.1f}–{max(own):.1f} µs{control}; "
                 f"zero-filled loan {lo[0]['zeroed_loan']:.0f}–{lo[-1]['zeroed_loan']:.0f} µs)",
                 flat <= 1.5))
    mp = next((d for d in dm if d["config"].endswith("200mp.toml")), None)
    if mp:
        rate = min(mp["ffov_fps"] or 0, mp["roi_fps"] or 0)
        rows.append(("200 MP profile: FFoV and ROI published", "≥ 15 fps", f"{rate:.1f} fps",
                     rate >= 15))
        # A stats window can see a few more frames than its length allows (rates over a
        # window of whole frames): a negative loss is none.
        lost = max(0.0, 1 - rate / mp["sensor_fps"])
        rows.append(("200 MP profile: sensor frames not published", "< 1 %",
                     f"{100 * lost:.1f} % ({rate:.1f} of {mp['sensor_fps']:.0f} fps)",
                     lost < 0.01))
    st = [r for r in rd["rows"] if r["scene"] == "soccer, static"]
    if st:
        # Steady state: the medians (the means include the first frames, which build the
        # background once).
        col = next(k for k in st[0] if k.startswith("Renderer, ") and k.endswith("median ms"))
        ms = sum(num(r[col]) for r in st)
        share = ms * 30 / 10
        rows.append(("default configuration: rendering FFoV + ROI at 30 fps (Renderer, "
                     "medians)", "≤ 10 % of a core", f"{share:.1f} %", share <= 10))
    for r in rd["rows"]:
        sp = num(r.get("speed-up (2 threads, medians)") or list(r.values())[-1])
        rows.append((f"renderer per pixel: {r['scene']}, {r['read-out']}", "≥ 10× today's",
                     f"{sp:.1f}×", sp >= 10))
    if prev_ttff:
        s = prev_ttff["seconds"]
        rows.append((f"time to first frame, README command 1 on a fresh clone "
                     f"({prev_ttff['date']}, {prev_ttff['commit']})", "≤ 10 min",
                     f"{s // 60} min {s % 60} s", s <= 600))
    for d in rt["detector"]:
        rows.append((f"tract / onnxruntime: {d['component']}, {d['threads']:.0f} thread(s)",
                     "≤ 1.2×", f"{d['ratio']:.2f}× ({d['tract_ms']:.1f} / {d['ort_ms']:.1f} ms)",
                     d["ratio"] <= 1.2))
    for d in rt["encoder"]:
        rows.append((f"tract / onnxruntime: {d['component']}, {d['threads']:.0f} thread(s)",
                     "≤ 1.5×", f"{d['ratio']:.2f}× ({d['tract_ms']:.2f} / {d['ort_ms']:.2f} ms)",
                     d["ratio"] <= 1.5))
    for c in rt["control_delay"]:
        med = num(c.get("median frames"))
        what = ", ".join(f"{k} {v}" for k, v in c.items() if k not in ("median frames", "max frames"))
        rows.append((f"control delay (fovea-bench-runtime: {what})", "≤ 2 frames",
                     f"{c.get('median frames')} (max {c.get('max frames')})",
                     med is not None and med <= 2))
    for d in dm:
        if (d["control_delay_p50"] is not None and d["detector_p50_ms"]
                and d["config"] in DELAY_TARGET_CONFIGS):
            rows.append((f"control delay (`fovea stat`, {d['config']})", "≤ 2 frames",
                         f"{d['control_delay_p50']} (max {d['control_delay_max']})",
                         d["control_delay_p50"] <= 2))
    w("## Targets (issue 17)")
    w("")
    w("| figure | target | measured | |")
    w("| --- | --- | ---: | --- |")
    for what, target, got, ok in rows:
        w(f"| {what} | {target} | {got} | {verdict(ok)} |")
    w("")
    # ---- transport
    w("## Transport by frame size")
    w("")
    w("`target/release/fovea-bench-transport`: two processes, one frame in flight; the sender "
      "stamps CLOCK_MONOTONIC just before the hand-off, the receiver when the whole frame is "
      "available to it. *Hand-off*: iceoryx2 with the payload left unwritten (the hand-off "
      "alone), the receiver sleeping on the frame event as fovea's clients do (`next`); "
      "*polled*: the same hand-off to a receiver polling on a core of its own "
      "(`next_polling`), which takes the kernel's wake-up of a sleeping thread out: what is "
      "left is the transport; *after write*: every byte written just before the send, as a "
      "driver does, the receiver sleeping; "
      "*socket*: a Unix stream socket (two copies through the kernel). Sizes are measured in "
      "rounds that take them in turn. 36 MiB is the 200 MP profile's 4096×3072 RGB frame "
      "(37.7 MB). µs.")
    w("")
    w("| payload | hand-off p50 | p99 | polled p50 | p99 | after write p50 | p99 | socket p50 | "
      "p99 | socket / hand-off p50 | p99 |")
    w("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in tr["rows"]:
        w(f"| {r['size']} | {r['handoff_p50']:.1f} | {r['handoff_p99']:.1f} | "
          f"{r['polled_p50']:.1f} | {r['polled_p99']:.1f} | "
          f"{r['written_p50']:.1f} | {r['written_p99']:.1f} | {r['socket_p50']:.1f} | "
          f"{r['socket_p99']:.1f} | {r['ratio_p50']:.0f}× | {r['ratio_p99']:.0f}× |")
    w("")
    # ---- loans
    w("## The capture path's own CPU time per frame")
    w("")
    w("`cargo bench -p fovea_shm --bench loan`: the capture thread's calls (`FramePublisher::loan`, "
      "the driver's write, `FrameLoan::send` with its notify) with a subscriber receiving every "
      "frame, each step timed on the publishing thread's CPU clock; the driver is one "
      "`copy_from_slice` (no renderer), frames 2 ms apart. Frame by frame in turn: fovea's loan "
      "(no zero-fill), the same loan zero-filled (iceoryx2's `loan_slice`, fovea's loan before "
      "1627347), a send of a loan nobody wrote, and two controls: *warm*, an unwritten loan sent "
      "right after another (the calls alone, their data in the caches), and *after a private "
      "write*, an unwritten loan sent after as many bytes were written to private memory that "
      "neither iceoryx2 nor the kernel's shared-memory code touches. Where the second matches "
      "the written frame's own cost and the first stays flat, what grows with the frame is the "
      "write's eviction of caches and TLB entries, paid by whatever runs after it, not the "
      "transport. Own = loan + send. µs, medians.")
    w("")
    w("| frame | loan | send | own | zero-filled loan | its own | driver's write | "
      "send, nothing written | own, warm | own after a private write |")
    w("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in res["loan"]["rows"]:
        w(f"| {r['size']} | {r['loan']:.1f} | {r['send']:.1f} | {r['own']:.1f} | "
          f"{r['zeroed_loan']:.1f} | {r['zeroed_own']:.1f} | {r['write']:.1f} | "
          f"{r['send_unwritten']:.1f} | {r.get('warm_own', float('nan')):.1f} | "
          f"{r.get('after_private_own', float('nan')):.1f} |")
    w("")
    # ---- daemon
    w("## The daemon per configuration")
    w("")
    w("`fovead --config C` on its built-in mock sensor (which renders every frame inside the "
      "capture thread: its cost is part of the daemon's CPU), measured after the first stats "
      "line + 3 s: CPU from `/proc/PID/stat` (one core = 100 %), RSS and peak RSS from "
      "`/proc/PID/status`, rates, latency and control delay from `fovea stat --json` over the "
      "same window. Sensor frames not published = 1 − published rate / configured rate.")
    w("")
    w("| configuration | sensor fps | FFoV / ROI published fps | CPU | RSS (peak) MiB | "
      "capture→publish p50 / p99 ms | detector p50 ms | control delay p50 (max) frames |")
    w("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for d in dm:
        det = f"{d['detector_p50_ms']:.1f}" if d["detector_p50_ms"] else "–"
        cd = (f"{d['control_delay_p50']} ({d['control_delay_max']})"
              if d["control_delay_p50"] is not None else "–")
        w(f"| `{d['config']}` | {d['sensor_fps']:g} | {f1(d['ffov_fps'])} / {f1(d['roi_fps'])} | "
          f"{d['cpu_percent']:.0f} % | {f1(d['rss_mib'], '.0f')} ({f1(d['peak_rss_mib'], '.0f')}) | "
          f"{f1(d['publish_p50_ms'])} / {f1(d['publish_p99_ms'])} | {det} | {cd} |")
    w("")
    # ---- renderer
    w("## The scene renderer")
    w("")
    w("`cargo bench -p fovea_scene --bench render -- --frames 20`: the read-outs the mock "
      "sensor makes per frame (the FFoV of the whole field; a full-resolution ROI that moves by "
      "2 % of the sensor's width a frame) rendered by `Scene::render_per_pixel` (every pixel "
      "evaluated: the renderer before issue 17, and the reference), by `Scene::render` (one "
      "call, from column tables, nothing kept), by `Renderer` on one thread and on every core, "
      "call by call in one run; their bytes are compared. Means include the first frames, "
      "which build the background. The speed-up is per-pixel / `Renderer` on every core.")
    w("")
    w(rd["text"])
    w("")
    # ---- runtime
    w("## Detector, ROI encoder and control delay (`fovea-bench-runtime`)")
    w("")
    w("tract against onnxruntime on the same ONNX file, input and thread count, taking turns "
      "of five calls in one run; fovea's graph passes against tract's stock ones; then the "
      "daemon in-process for the end-to-end control delay (frames from a plan's source frame "
      "to the first frame it commanded). Its output as printed:")
    w("")
    w(rt["text"].strip())
    w("")
    # ---- ttff
    w("## Time to first frame")
    w("")
    if prev_ttff:
        s = prev_ttff["seconds"]
        w(f"`scripts/time-to-first-frame.sh` ({prev_ttff['date']}, commit {prev_ttff['commit']}): "
          f"README command 1 (`scripts/run-mock.sh`) on a fresh clone, from the clone to "
          f"fovead's first stats line: **{s // 60} min {s % 60} s** (crates already downloaded, "
          f"Debian packages already installed). `scripts/benchmarks.py --ttff` measures it again.")
        earlier = prev_ttff.get("earlier", [])
        if earlier:
            w("")
            w("Earlier measurements by the same script (the machine's speed differs between "
              "sessions):")
            w("")
            for e in earlier:
                w(f"- {e['date']}, commit {e['commit']}: {e['seconds']} s"
                  + (f" ({e['note']})" if e.get("note") else ""))
    else:
        w("Not measured yet: `scripts/benchmarks.py --ttff`.")
    w("")
    return "\n".join(L)


def cpu_check():
    """Milliseconds one fixed piece of work takes on one core now (best of 5): printed at the
    start and the end of a run, so that a reader sees how fast the machine was, and whether it
    changed during the run (this VM's speed moves by up to 2x within minutes)."""
    best = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        x = 0
        for i in range(1_000_000):
            x ^= (x * 31 + i) & 0xFFFFFFFF
        best = min(best, time.perf_counter() - t)
    return round(best * 1e3, 1)


def cpu_times():
    """The machine's CPU time so far from /proc/stat, in clock ticks: (all, steal). Steal is
    time the hypervisor ran something else while a vCPU had work."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    return sum(fields[:8]), (fields[7] if len(fields) > 7 else 0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks.md"))
    ap.add_argument("--json", default=str(ROOT / "docs" / "benchmarks.json"))
    ap.add_argument("--seconds", type=int, default=20, help="daemon run per configuration")
    ap.add_argument("--skip-build", action="store_true")
    ap.add_argument("--ttff", action="store_true", help="also time README command 1 afresh")
    ap.add_argument("--from-json", action="store_true",
                    help="only rewrite the page from the numbers in --json (no runs)")
    a = ap.parse_args()
    if a.from_json:
        res = json.loads(Path(a.json).read_text())
        Path(a.out).write_text(page(res, res.get("ttff")))
        say(f"wrote {a.out} from {a.json}")
        return
    LOGS.mkdir(parents=True, exist_ok=True)
    if not a.skip_build:
        run(["cargo", "build", "--release", "--locked", "-p", "fovea_daemon", "-p", "fovea_cli",
             "-p", "fovea_bench"], "build")
    prev = {}
    if Path(a.json).exists():
        prev = json.loads(Path(a.json).read_text())
    res = {
        "date": datetime.datetime.now().strftime("%Y-%m-%d %H:%M"),
        "commit": git_rev(),
        "machine": {"cpus": os.cpu_count(), "kernel": platform.release(),
                    "cpu": next((l.split(":", 1)[1].strip() for l in
                                 Path("/proc/cpuinfo").read_text().splitlines()
                                 if l.startswith("model name")), "?")},
    }
    ticks0 = cpu_times()
    res["cpu_check_ms"] = [cpu_check()]
    say(f"CPU check: {res['cpu_check_ms'][0]} ms")
    res["transport"] = transport()
    res["loan"] = loans()
    res["render"] = renderer()
    res["daemon"] = [daemon_measured(label, c, a.seconds) for label, c, _ in CONFIGS]
    res["runtime"] = runtime()
    res["cpu_check_ms"].append(cpu_check())
    ticks1 = cpu_times()
    total = ticks1[0] - ticks0[0]
    res["steal_percent"] = round(100.0 * (ticks1[1] - ticks0[1]) / total, 1) if total > 0 else None
    say(f"CPU check at the end: {res['cpu_check_ms'][1]} ms")
    res["ttff"] = prev.get("ttff")
    if a.ttff:
        # The new figure; the earlier ones stay beside it (the machine's speed varies by
        # up to 2x between sessions, so one figure alone says little).
        new, old = ttff(), prev.get("ttff")
        if old:
            new["earlier"] = [{k: v for k, v in old.items() if k != "earlier"}] + old.get("earlier", [])
        res["ttff"] = new
    Path(a.out).write_text(page(res, res["ttff"]))
    Path(a.json).write_text(json.dumps(res, indent=1, ensure_ascii=False) + "\n")
    say(f"wrote {a.out} and {a.json}")


if __name__ == "__main__":
    main()
