#!/usr/bin/env python3
"""Whole-process timings of bgsim (docs/performance.md): each case run several times, the
medians of wall time and of CPU time (user + system, from the kernel's rusage of the child) and
the largest resident set reported as a Markdown table.

    tests/bench/cli_bench.py [--bgsim build/release/tools/bgsim/bgsim] [--runs 11] [--quick]
                             [--only NAME,...] [--before]

Run from the repository's root; output files go to a temporary folder. --quick skips the
10^4-cell chain (tens of seconds); --runs sets the repetitions of the small cases (the large ones
run 3 times). Never run by ctest: speed is measured, not asserted.
"""
import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time


def measure(argv, runs):
    # posix_spawn (vfork) rather than fork, so that the child's CPU time does not include
    # copying this interpreter's page tables; the largest resident set from /usr/bin/time, as a
    # child forked from Python would start with Python's.
    walls, cpus = [], []
    devnull = os.open(os.devnull, os.O_WRONLY)
    actions = [(os.POSIX_SPAWN_DUP2, devnull, 1), (os.POSIX_SPAWN_DUP2, devnull, 2)]
    for _ in range(runs):
        start = time.perf_counter()
        pid = os.posix_spawn(argv[0], argv, os.environ, file_actions=actions)
        _, status, usage = os.wait4(pid, 0)
        walls.append(time.perf_counter() - start)
        cpus.append(usage.ru_utime + usage.ru_stime)
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            sys.exit(f"{' '.join(argv)}: exit {code}")
    os.close(devnull)
    with tempfile.NamedTemporaryFile("r") as rss:
        subprocess.run(["/usr/bin/time", "-f", "%M", "-o", rss.name, *argv], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        kilobytes = int(rss.read().split()[-1])
    return statistics.median(walls), statistics.median(cpus), kilobytes


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--bgsim", default="build/release/tools/bgsim/bgsim")
    parser.add_argument("--runs", type=int, default=11)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--only", default="")
    parser.add_argument("--before", action="store_true",
                        help="a bgsim from before --states, which wrote every state by default")
    args = parser.parse_args()
    out = tempfile.mkdtemp(prefix="bgsim-bench-")
    qcar = "models/examples/quarter_car.bg"
    chain = "tests/bench/chain.bg"
    b = args.bgsim
    outputs = "--output=" + ",".join(f"v{j}" for j in range(1, 11))
    cases = [
        ("/bin/true (process start-up of this machine)", ["/bin/true"], args.runs),
        ("version", [b, "--version"], args.runs),
        ("check quarter car", [b, "check", qcar], args.runs),
        ("quarter car 10 s at 1 ms, outputs",
         [b, "simulate", qcar, "--output=body_acc,deflection_rate,tyre_force", "-o",
          f"{out}/q.csv"], args.runs),
        ("quarter car 10 s at 1 ms, --states",
         [b, "simulate", qcar, "--states", "-o", f"{out}/qs.csv"], args.runs),
        ("chain 200, 10 outputs", [b, "simulate", chain, outputs, "-o", f"{out}/c.csv"], 5),
        ("chain 200, --states", [b, "simulate", chain, "--states", "-o", f"{out}/cs.csv"], 5),
        # The exact run asked for: above 128 states, the sparse exponential (docs/simulation.md).
        ("chain 200, 10 outputs, --solver exact",
         [b, "simulate", chain, outputs, "--solver", "exact", "-o", f"{out}/ce.csv"], 5),
        ("chain 1000 equations JSON",
         [b, "demo", "chain", "1000", "--format", "json", "-o", f"{out}/c.json"], 3),
    ]
    if not args.quick:
        cases.append(("chain 10^4, 10 outputs",
                      [b, "simulate", chain, "--set", "cells=10000", outputs, "--no-progress",
                       "-o", f"{out}/c4.csv"], 3))
        cases.append(("chain 10^4, 10 outputs, --solver exact",
                      [b, "simulate", chain, "--set", "cells=10000", outputs, "--no-progress",
                       "--solver", "exact", "-o", f"{out}/c4e.csv"], 3))
    only = [name for name in args.only.split(",") if name]
    print(f"bgsim: {b}")
    print("| case | wall (median) | CPU (median) | max RSS |")
    print("|---|---|---|---|")
    for name, argv, runs in cases:
        if only and not any(o in name for o in only):
            continue
        if args.before:
            argv = [a for a in argv if a != "--states"]
        wall, cpu, rss = measure(argv, runs)
        print(f"| {name} | {wall * 1e3:.1f} ms | {cpu * 1e3:.1f} ms | {rss / 1024:.1f} MB |",
              flush=True)


if __name__ == "__main__":
    main()
