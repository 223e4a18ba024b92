# treewind demo (`make demo`): one quaking aspen in the coarse FLIP wind, two-way coupled on
# its grid [Selino 2011, §3, §3.3]: the crown slows the air and the air's lost momentum
# is the drag on the branches. Sub-grid gusts: U = u + alpha sqrt(k) V with k
# from the tke budget [§3.1]: k-epsilon on the wind particles (the approaching wind
# carries the surface layer's tke; the crown's shear adds more to its wake) and the
# arboreal tke the segments hold. About 15 s on 2 cores:
#   treewind simulate configs/demo.yaml -o out/demo
# It writes every output: cache/, gltf/stand.glb, usd/stand.usdc and exr/ slices.
# `treewind config check configs/flip_demo.yaml` prints every value. SI units.

seed: 0

time:
  fps: 24
  duration: 3.0             # s
  cfl: 1.0                  # particles move at most one cell a wind step
  max_substeps: 8

domain:
  size: [24.0, 12.0, 16.0]  # m: x downwind (inflow at x = 0), y lateral, z up
  cell: 0.5                 # m: 0.25-0.5 for one tree
  particles_per_cell: 8
  lateral: periodic         # periodic | slip

wind:
  model: flip
  profile:
    type: log
    roughness_length: 0.05  # m
    reference_height: 10.0  # m
  event:
    - {t: 0.0, speed: 4.0}  # m/s at the reference height
  transfer: flip            # flip (FLIP/PIC blend) | apic (affine: less diffusion)
  flip_ratio: 0.95          # of the FLIP/PIC blend

turbulence:
  enabled: true             # false: no synthesised turbulence (thesis Fig. 4.3, left)
  strain: grid              # grid (fast) | particles (the thesis's six-point sampling)
  inflow: equilibrium       # tke of the approaching wind: equilibrium | floor
  alpha: 0.8165             # sqrt(2/3): variance 2k/3 per axis

noise:
  size: 256

coupling:
  two_way: true

trees:
  - source: weberpenn
    species: quaking_aspen
    position: [6.0, 0.0, 0.0]
    seed: 1

output:
  dir: out/demo
  exr:                      # slices of the wind: exr/<name>.NNNN.exr (u.x u.y u.z k eps)
    every: 6                # frames
    slices:
      xz_center: {axis: y, at: 0.0}   # the vertical plane through the tree, along the wind
      canopy: {axis: z, at: 8.0}      # a horizontal plane through the crown
