"""`make bench`: run every benchmark, print a table, keep the figures in out/bench/.

Throughput after warm-up; compilation reported apart. Medians over repeats.
`python benchmarks/run.py coupled flip` runs only those modules (bench_<name>.py), in
that order, and writes out/bench/bench-<names>.json; `make bench ONLY="coupled"` too.
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_branches  # noqa: E402
import bench_coupled  # noqa: E402
import bench_flip  # noqa: E402
import bench_noise  # noqa: E402
import bench_outputs  # noqa: E402
import bench_threads  # noqa: E402
import bench_trees  # noqa: E402

from treewind.machine import describe as describe_machine  # noqa: E402

#: every module, in the order `make bench` runs them
MODULES = {
    "threads": bench_threads,
    "noise": bench_noise,
    "trees": bench_trees,
    "branches": bench_branches,
    "flip": bench_flip,
    "coupled": bench_coupled,
    "outputs": bench_outputs,
}


def main(names: list[str]) -> int:
    unknown = [n for n in names if n not in MODULES]
    if unknown:
        print(f"unknown benchmark {', '.join(unknown)}; one of {', '.join(MODULES)}")
        return 2
    info = describe_machine()
    print("machine: " + ", ".join(f"{k} {v}" for k, v in info.items()))
    rows = []
    for name in names or MODULES:
        rows += MODULES[name].run()
    width = max(len(r["benchmark"]) for r in rows)
    for r in rows:
        print(
            f"  {r['benchmark']:<{width}}  median {r['median_s'] * 1e3:9.2f} ms"
            f"  (min {r['min_s'] * 1e3:.2f} ms, n={r['repeats']})  {r['rate']}"
        )
        for key, value in r.items():
            if key.startswith("first_call"):
                print(f"  {'':<{width}}  {key}: {value:.2f} s")
    out = Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    target = out / ("bench.json" if not names else f"bench-{'-'.join(names)}.json")
    target.write_text(json.dumps({"machine": info, "results": rows}, indent=2))
    print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
