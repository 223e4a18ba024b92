# A shelterbelt: a row of young quaking aspens 2 m apart across the wind (periodic
# sides make it endless), for the wake profile behind it against shelterbelt
# measurements (Loeffler et al. 1992: minimum wind 29-71% of the open wind, 2-6 heights
# downwind; Brandle & Finch: shelter up to 30 H). The box reaches 32 tree heights past
# the row, and the run lasts until the wake has filled it. The xz slice between two
# trees shows the wake; `make validate-slow` reads its time average at half the tree
# height (the last 8 s) against them:
#   treewind simulate configs/windbreak.yaml
#   treewind slices out/windbreak
# About 27 minutes on 2 cores (1,296 frames, measured beside the test suite). SI units.

seed: 0

time:
  fps: 24
  duration: 54.0            # s: the wake takes ~45 s to cross the box
  max_substeps: 4           # the wind's CFL needs 2 a frame; the implicit drag, none more

domain:
  size: [240.0, 8.0, 24.0]  # m: 8 m across (4 trees, periodic), 32 tree heights of wake
  cell: 1.0
  particles_per_cell: 8
  lateral: periodic

wind:
  model: flip
  profile: {type: log, roughness_length: 0.05, reference_height: 10.0}
  event:
    - {t: 0.0, speed: 6.0}

turbulence:
  enabled: true

coupling:
  two_way: true

stand:
  layout: grid
  rows: 1
  cols: 4
  spacing: [2.0, 2.0]
  origin: [12.0, 0.0]        # centre of the row
  tree:
    source: weberpenn
    species: quaking_aspen
    params: {Scale: 6, ScaleV: 0}

output:
  dir: out/windbreak
  exr:
    every: 6                # 4 slices a second for the time average
    slices:
      xz_center: {axis: y, at: 0.0}
