"""Does the CPU name LLVM compiles for change the speed of the pair loop? (docs/performance.md,
"On the Zen 5 machine").

    PYTHONPATH=. /usr/bin/python3 benchmarks/cpu_name.py [--name znver3] [--pairs 5] [--work benchmarks/work]

Numba compiles for llvmlite's host CPU name unless ``NUMBA_CPU_NAME`` is set; the LLVM of Debian
12's Numba (LLVM 14) calls a CPU it does not know ``generic`` (Zen 5, for one), and tunes for it
accordingly. On the settled pile of benchmarks/dem_throughput.py (made here when missing), one
thread, this script

1. compiles the serial step loop ``dem._kernels.soft.run_steps`` twice, each in a fresh process
   with an empty ``NUMBA_CACHE_DIR`` — for the host's name and for ``--name`` — and counts in its
   assembly the references to 512-, 256- and 128-bit registers and the packed and scalar double
   instructions (how much LLVM vectorised);
2. times ``advance(3000)`` − ``advance(500)`` on fresh resumes of the pile, ``--pairs`` times for
   each name, alternated, each in a fresh process with the on-disk cache (its first run of a name
   compiles it into the cache and is not timed), and prints µs per step and ⟨z⟩ after the run (the
   same bits for both names: the kernels take no reassociation or FMA contraction, dem/jit.py).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

_ASM = r"""
import json, re, sys
from dem import Simulation
s = Simulation.resume(sys.argv[1], threads=1); s.advance(5)
from dem._kernels import soft
import llvmlite.binding as ll
out = dict(host=ll.get_host_cpu_name(), zmm=0, ymm=0, xmm=0, packed=0, scalar=0, lines=0)
for ov in soft.run_steps.overloads.values():
    asm = ov.library.get_asm_str()
    out["lines"] += asm.count("\n")
    for reg in ("zmm", "ymm", "xmm"):
        out[reg] += len(re.findall("%" + reg + r"\d+", asm))
    out["packed"] += len(re.findall(r"\bv\w*pd\b", asm))
    out["scalar"] += len(re.findall(r"\bv\w*sd\b", asm))
print("RESULT " + json.dumps(out))
"""

_TIME = r"""
import json, sys, time
import numpy as np
from dem import Simulation
ts = {}
for n in (500, 3000):
    s = Simulation.resume(sys.argv[1], threads=1)
    a = time.perf_counter(); s.advance(n); ts[n] = time.perf_counter() - a
print("RESULT " + json.dumps(dict(us=(ts[3000] - ts[500]) / 2500 * 1e6, zavg=float(np.mean(s.state.x[:, 2])))))
"""


def _run(code: str, pile: Path, env: dict) -> dict:
    r = subprocess.run([sys.executable, "-c", code, str(pile)], env=env, capture_output=True, text=True,
                       timeout=1800)
    if r.returncode != 0:
        raise SystemExit(f"cpu_name: a child failed:\n{r.stderr[-3000:]}")
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--name", default="znver3", help="the CPU name to compare with the host's (default znver3)")
    ap.add_argument("--pairs", type=int, default=5, help="alternated timing pairs (default 5)")
    ap.add_argument("--work", default=str(REPO / "benchmarks" / "work"), help="work folder (the pile's home)")
    a = ap.parse_args(argv)
    if a.pairs < 1:
        raise SystemExit(f"--pairs = {a.pairs}: allowed an integer >= 1")
    import dem_throughput as dt
    work = Path(a.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    dt.prepare_pile(work)
    pile = dt.pile_dir(work)
    base = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    base.pop("NUMBA_CPU_NAME", None)
    envs = {"host": base, a.name: dict(base, NUMBA_CPU_NAME=a.name)}
    print("| compiled for | llvmlite's host name | asm lines | zmm refs | ymm refs | xmm refs | packed-double ops "
          "| scalar-double ops |\n|---|---|---|---|---|---|---|---|")
    for label, env in envs.items():
        with tempfile.TemporaryDirectory() as cache:
            r = _run(_ASM, pile, dict(env, NUMBA_CACHE_DIR=cache))
        print(f"| {label} | {r['host']} | {r['lines']} | {r['zmm']} | {r['ymm']} | {r['xmm']} | {r['packed']} "
              f"| {r['scalar']} |", flush=True)
    for env in envs.values():                     # compile each into the on-disk cache, untimed
        _run(_TIME, pile, env)
    times = {k: [] for k in envs}
    for i in range(a.pairs):
        for label, env in envs.items():
            r = _run(_TIME, pile, env)
            times[label].append(r["us"])
            print(f"[{i + 1}/{a.pairs}] {label}: {r['us']:.0f} us per step, <z> = {r['zavg']!r}", flush=True)
    print("\n| compiled for | us per step, per run | median |\n|---|---|---|")
    for label, t in times.items():
        print(f"| {label} | {', '.join(f'{v:.0f}' for v in t)} | {statistics.median(t):.0f} |")


if __name__ == "__main__":
    main()
