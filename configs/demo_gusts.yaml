# The demo's quaking aspen, with its drawn-wood mechanics, two-way coupled with the FLIP
# wind in a turbulent 8 m/s surface layer (issue 33): a Mann box of surface-layer
# turbulence (Mann 1994; IEC 61400-1 Annex C; sigma_u = 2.4 u* of the log profile)
# enters through the inflow face and fills the box at the start, and the LES closure
# (Deardorff's sub-grid e, the default with a turbulent inflow) lets its gusts live.
# The box keeps the gusts of four 0.5 m cells and longer (up to about 4 Hz at 8 m/s);
# the energy of the shorter ones enters as the particles' sub-grid e, which the
# spectral noise carries on the branches from 4 Hz to noise.max_freq.
#   treewind simulate configs/demo_gusts.yaml
#   treewind preview out/demo_gusts
seed: 0                     # the one seed of the run; same config + seed = same output

time:
  fps: 24                   # output frames per second
  duration: 20.0            # s (or give `frames:` instead)
  cfl: 1.0                  # particles move at most one cell a wind step
  max_substeps: 8           # substeps per frame: 20 a period of the first mode, up to this

domain:
  size: [24.0, 12.0, 16.0]  # m: x downwind (inflow at x = 0), y lateral, z up
  cell: 0.5                 # m: 0.25-0.5 for one tree
  particles_per_cell: 8
  lateral: periodic         # periodic | slip

wind:
  model: flip               # the coupled FLIP wind
  profile:
    type: log               # log | power | uniform
    roughness_length: 0.05  # m, z0: short grass
    reference_height: 10.0  # m, where the event speeds below apply
  event:
    - {t: 0.0, speed: 8.0}  # m/s at the reference height: a moderate breeze
  inflow:
    model: mann             # the turbulent inflow; L = 5.6 m (IEC at 10 m)

turbulence:
  closure: les              # les (the default with the inflow) | rans (a steady mean flow)
  alpha: 0.8165             # noise gain; sqrt(2/3) gives variance 2e/3 per axis

noise:
  size: 256

coupling:
  two_way: true

trees:
  - source: weberpenn
    species: quaking_aspen  # a Weber & Penn 1995 preset (or `file:` an Arbaro XML)
    position: [6.0, 0.0, 0.0]
    seed: 1

branches:
  model: articulated        # articulated (Quigley et al. 2017) | independent (thesis)
  stiffness: drawn          # the drawn wood's compliance lumped at the joints
  species_wood: true        # the preset's green wood, Huber value, anchorage class
  damping: structural       # each joint c = 2 zeta sqrt(k J); the drag adds the rest
  damping_ratio: 0.03       # the wood's structural ratio (measured < 0.05)
  gravity: true             # self-weight; the drawn shape is the rest pose
  anchorage:
    model: spring           # the root plate: k_r = C_reg stem weight / 2.5 degrees
    rooting: medium         # shallow | medium | deep

output:
  dir: out/demo_gusts
  exr:                      # slices of the wind: exr/<name>.NNNN.exr (u.x u.y u.z k eps)
    every: 12               # frames
    slices:
      xz_center: {axis: y, at: 0.0}   # the vertical plane through the tree, along the wind
