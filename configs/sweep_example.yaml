# A small sweep (`treewind sweep configs/sweep_example.yaml`): the demo's coupled aspen
# in two wind speeds x two tree seeds (two different aspens of the same species), each
# run simulated and analysed as one Dask task on a LocalCluster of this machine's
# cores. Writes out/sweep_example/sweep.json (the index), sweep.csv (one row per run:
# parameters, status, analysis summary) and runs/run-NNNN/.
# About a minute on 2 cores (266-294 runs/hour). --resume continues an interrupted sweep.

base: demo.yaml              # the run config every run starts from (relative to here)

set:                         # for every run: shorter, and only the cache and analysis
  time.duration: 2.0
  output.gltf.enabled: false
  output.usd.enabled: false
  output.exr.slices: {}

axes:                        # dotted key -> values: a list, range(...) or linspace(a, b, n)
  wind.event[0].speed: [4.0, 8.0]
  trees[0].seed: range(1, 3)

combine: product             # product: every combination; zip: the axes in step

output: out/sweep_example

analyze:                     # what `treewind analyze` summarises of each run
  start: 1.0                 # s: skip the first second (the wind meeting the tree)
  select: tips
  plots: true                # each run's PNG plots too (about 3 s a run)
