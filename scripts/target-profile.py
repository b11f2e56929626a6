#!/usr/bin/env python3
"""Where the board's instructions go: a flat profile of a firmware ELF run under QEMU.

Runs the ELF (by default `aloft-step-cost`, the control step's cost binary) on QEMU's
`netduinoplus2` with `-d in_asm,exec,nochain`, so QEMU logs every translation block it
translates (its instructions) and every block it executes (its address). Each function's
self cost is the instructions of the blocks executed inside it; the callers of a function are
the functions whose block ran just before its entry. Prints the functions by self cost, per
unit of `--per` (the step-cost binary runs 6,000 frames, each a control step of one controller
and a whole frame of its twin).

    python3 scripts/target-profile.py [--elf ELF] [--per 6000] [--top 40] [--callers memcpy]

Needs `qemu-system-arm` and `arm-none-eabi-nm`; the log is about 1.6 GB in a temporary
directory, removed afterwards.
"""
import argparse
import bisect
import collections
import os
import subprocess
import sys
import tempfile

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("--elf", default="target/thumbv7em-none-eabihf/firmware/aloft-step-cost")
ap.add_argument("--per", type=float, default=6000.0, help="divide the counts by this")
ap.add_argument("--top", type=int, default=40)
ap.add_argument("--until", default="aloft_step_cost::maths",
                help="stop counting at the first entry of a function whose name contains this "
                     "(the step-cost binary's maths table, after its frames)")
ap.add_argument("--callers", action="append", default=[],
                help="also list the callers of functions whose name contains this")
a = ap.parse_args()

syms = []
nm = subprocess.run(["arm-none-eabi-nm", "-S", "-C", "--defined-only", a.elf],
                    capture_output=True, text=True, check=True).stdout
for line in nm.splitlines():
    p = line.split(None, 3)
    if len(p) == 4 and p[2] in "tTW" and int(p[1], 16) > 0:
        syms.append((int(p[0], 16) & ~1, int(p[1], 16), p[3]))
syms.sort()
starts = [s[0] for s in syms]


def function(pc):
    i = bisect.bisect_right(starts, pc) - 1
    if i >= 0 and pc < syms[i][0] + syms[i][1]:
        return syms[i][2]
    return "?"


with tempfile.TemporaryDirectory() as tmp:
    log = os.path.join(tmp, "qemu.log")
    subprocess.run(["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
                    "-icount", "shift=0", "-semihosting-config", "enable=on,target=native",
                    "-d", "in_asm,exec,nochain", "-D", log, "-kernel", a.elf],
                   check=True, stdout=subprocess.DEVNULL, timeout=1800)
    size = {}            # block address -> instructions (the last translation of it)
    runs = collections.Counter()
    calls = collections.Counter()
    entry = {s[0]: s[2] for s in syms}
    stop = {s[0] for s in syms if a.until and a.until in s[2]}
    block, n, prev = None, 0, None
    with open(log, errors="replace") as f:
        for line in f:
            if line.startswith("Trace"):
                if block is not None:
                    size[block], block = n, None
                pc = int(line.split("[", 1)[1].split("/", 2)[1], 16)
                if pc in stop:
                    break
                runs[pc] += 1
                if pc in entry and prev is not None:
                    calls[(entry[pc], prev)] += 1
                prev = pc
            elif line.startswith("0x"):
                if block is None:
                    block, n = int(line[2:10], 16), 0
                n += 1
            elif line.startswith("IN:"):
                if block is not None:
                    size[block] = n
                block = None

cost = collections.Counter()
for pc, k in runs.items():
    cost[function(pc)] += k * size.get(pc, 1)
total = sum(cost.values())
print(f"{total / a.per:,.0f} instructions per unit ({total:,} in all)")
print(f"{'per unit':>9} {'share':>6}  function")
for name, c in cost.most_common(a.top):
    print(f"{c / a.per:9,.0f} {100 * c / total:5.1f}%  {name}")
for want in a.callers:
    print(f"\ncallers of functions matching {want!r} (entries per unit):")
    by = collections.Counter()
    for (callee, prev), k in calls.items():
        if want in callee:
            by[function(prev)] += k
    for name, k in by.most_common(15):
        print(f"{k / a.per:9,.1f}  {name}")
