# The demo's quaking aspen with its drawn-wood mechanics (as aspen_drawn_wood.yaml) in a
# prescribed 8 m/s wind that carries gusts: a Mann box of surface-layer turbulence
# (Mann 1994; IEC 61400-1 Annex C) moving past the tree with the mean wind (issue 33;
# `demo_gusts.yaml` is the same tree in the coupled FLIP wind). The box resolves gusts
# down to about two of its 0.5 m cells; the spectral noise is off, because at 8 m/s the
# box already carries its band.
#   treewind simulate configs/aspen_gusts.yaml
#   treewind preview out/aspen_gusts
seed: 0                     # the one seed of the run; same config + seed = same output

time:
  fps: 24                   # output frames per second
  duration: 20.0            # s (or give `frames:` instead)
  max_substeps: 8           # substeps per frame: 20 a period of the first mode, up to this

domain:                     # the box of the FLIP wind (used by wind.model: flip)
  size: [24.0, 12.0, 16.0]  # m: x downwind, y lateral, z up
  cell: 0.5                 # m; 0.25-0.5 for one tree, about 1.6 for a stand

wind:
  model: prescribed         # prescribed (one way) | flip (the coupled FLIP wind)
  profile:
    type: log               # log | power | uniform
    roughness_length: 0.05  # m, z0: short grass
    reference_height: 10.0  # m, where the event speeds below apply
  event:                    # piecewise-linear mean speed at the reference height
    - {t: 0.0, speed: 0.0}
    - {t: 2.0, speed: 8.0}  # m/s: a moderate breeze, ramped up over two seconds
  inflow:
    model: mann             # sigma_u = 2.4 u* of the log profile (20% here), L = 5.6 m

turbulence:
  enabled: false            # the box carries the gusts; no noise on top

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
  dir: out/aspen_gusts
  # cache/ (npz per frame), gltf/stand.glb (the animated, skinned tree) and
  # usd/stand.usdc (branch curves and tips) are written by default; the EXR slices of
  # the wind are written for the planes named here (`treewind slices out/aspen_gusts` renders
  # them as PNGs).
  exr:
    every: 12               # frames
    slices:
      xz_center: {axis: y, at: 0.0}  # the vertical plane along the wind through the tree
