"""Validation case: an empty FLIP box in a turbulent inflow (issue 33, "Empty box,
turbulent inflow, 60 s") [Panofsky & Dutton 1984; Kaimal et al. 1972; VALIDATION.md
"Turbulent wind for resolved gusts"].

The demo's domain (24 x 12 x 16 m, 0.5 m cells, periodic across) at 8 m/s over a log
profile (z0 = 0.05 m), the Mann box entering through the inflow face with the LES
closure (the defaults with `wind.inflow.model: mann`). At the demo tree's position
(x = 6 m, y = 0), 4-12 m up, the grid's velocity every wind step, the cells' sub-grid
e, and the box's own velocity there (what Taylor's frozen field would bring): sigma of
u, v, w (resolved, and resolved + 2e/3), the mean profile, and u's spectrum at 10 m.
"""

import numpy as np

from treewind.config.run import TreewindConfig
from treewind.parameters import flip_parameters, inflow_box, mean_wind, tke_parameters
from treewind.physics.closure import friction_velocity
from treewind.physics.flip import FlipWind
from treewind.physics.inflow import TurbulentInflow

HEIGHTS = np.arange(4.0, 12.01, 2.0)  # m
LATERAL = (0.0, 2.0, 5.0)  # m across the wind at 10 m: u's coherence at 2 m and 5 m
SPEED = 8.0  # m/s at 10 m


def turbulent_box(duration: float = 60.0, spin_up: float = 2.0):
    """Returns a dict of records after `spin_up` s: 'grid' and 'box' (T, Z, 3) m/s,
    'e' (T, Z) m^2/s^2, 'time' (T,) s, 'heights' (Z,) m, 'log' (Z,) the log law's u,
    'ustar' m/s, 'lateral' (T, 3) u at 10 m at LATERAL across the wind."""
    config = TreewindConfig.model_validate(
        {
            "domain": {"size": [24.0, 12.0, 16.0], "cell": 0.5, "lateral": "periodic"},
            "wind": {
                "model": "flip",
                "profile": {"roughness_length": 0.05, "reference_height": 10.0},
                "event": [{"t": 0.0, "speed": SPEED}],
                "inflow": {"model": "mann"},
            },
        }
    )
    seeds = np.random.SeedSequence(0).spawn(5)
    mean = mean_wind(config, seeds[0])
    flow = TurbulentInflow(inflow_box(config), mean, int(seeds[4].generate_state(1)[0]))
    params = flip_parameters(config, tke_parameters(config.turbulence), 1)
    wind = FlipWind(params, mean, inflow=flow)
    probe = np.column_stack([np.full(len(HEIGHTS), 6.0), np.zeros(len(HEIGHTS)), HEIGHTS])
    lateral = np.array([[6.0, y, 10.0] for y in LATERAL])
    t, grid, box, energy, times, across = 0.0, [], [], [], [], []
    while t < spin_up + duration:
        dt = min(wind.cfl_dt(1.0), 1.0 / 24.0)
        wind.step(dt, t)
        t += dt
        if t > spin_up:
            times.append(t)
            grid.append(wind.grid_velocity(probe))
            box.append(flow.velocity(probe, t) + wind.inflow(HEIGHTS, t))
            energy.append(wind._sample_tke(probe)[:, 0])
            across.append(wind.grid_velocity(lateral)[:, 0])
    return {
        "lateral": np.array(across),
        "grid": np.array(grid),
        "box": np.array(box),
        "e": np.array(energy),
        "time": np.array(times),
        "heights": HEIGHTS,
        "log": mean.velocity(probe, 1.0)[:, 0],
        "ustar": friction_velocity(mean.profile, SPEED),
    }


def kaimal_u(frequency: np.ndarray, z: float, speed: float, ustar: float) -> np.ndarray:
    """Kaimal et al. 1972: n S_u / u*^2 = 105 f / (1 + 33 f)^(5/3), f = n z / U; S_u in
    (m/s)^2 / Hz."""
    f = frequency * z / speed
    return 105.0 * f / (1.0 + 33.0 * f) ** (5.0 / 3.0) * ustar**2 / frequency


def iec_coherence(frequency: np.ndarray, r: float, speed: float, z: float = 10.0) -> np.ndarray:
    """IEC 61400-1 (Kaimal model): Coh = exp(-12 sqrt((f r / U)^2 + (0.12 r / L_c)^2)),
    L_c = 8.1 Lambda_1, Lambda_1 = 0.7 z (z <= 60 m)."""
    length = 8.1 * 0.7 * min(z, 60.0)
    return np.exp(-12.0 * np.sqrt((frequency * r / speed) ** 2 + (0.12 * r / length) ** 2))
