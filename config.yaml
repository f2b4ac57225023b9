# Full reproduction of van der Meer & Reimann, "Temperature Anisotropy in a Driven Granular Gas".
#
# Validated against scripts/schemas/config.schema.yaml (unknown keys are errors), then every grid
# point is checked by granular.params.build() before any job starts.
#
# Units: SI (m, s, Hz), m = k = 1 so temperatures are m^2/s^2.
#
# Structure of a scene:
#   physics      base parameters (granular.params.Physics fields); `defaults.physics` first
#   grid         axes expanded as a product, e.g. {e_p: [...], N: [...]};
#                a LIST of such mappings is the union of their products (fig3_inset)
#   match_frequency  (optional) f chosen per point so the predicted T_z equals the reference's
#   diagnostics  what the runs measure (granular.params.Diagnostics fields): profiles, hist, budget
#   control      run length (granular.params.RunControl fields; the seed is derived from physics)
#   theory       (optional) theory-grid overrides, e.g. a dense N axis for smooth lines
#
# Shared runs: every unique physics point is simulated ONCE (results/runs/<drive>/<point>.nc),
# whichever scenes need it. Its diagnostics are the union of the scenes' requests (flags OR-ed;
# widest profile range, finest dz; widest histogram velocity range, most bins — histogram layers
# must agree) and its run control is the most demanding (longest t_warmup / t_sample /
# min_t_sample, finest dt_sample; target_rel_err 0 (= never stop early) wins, else the smallest;
# max_cpu_s 0 (= unlimited) wins, else the largest). Here e.g. fig1a's point is also fig3's
# (N=50, e_p=0.9) and fig3_inset's (N=50, r_p=1.18 mm) point.
#
# Budgets: a run stops at t_sample simulated seconds, or once theta's relative standard error is
# below target_rel_err (after min_t_sample), or after max_cpu_s CPU seconds of event loop.

paths:
  results: results          # runs/, scenes/, theory/, figures/, logs/, benchmarks/, summary.csv
  figures: paper_figures    # fig1.pdf|png ... fig5.pdf|png, COMPARISON.md

plots:
  min_count_frac: 1.0e-3    # fig1: hide z bins with n(z) < 1e-3 max n
  max_rel_err: 0.1          # fig1: ... or with relative error of T_z(z) above 10 %
  n_sigma_agree: 3.0        # COMPARISON.md: "agrees within errors" within 3 standard errors;
  rel_tol_agree: 0.05       # beyond, "agrees within the model's accuracy" up to 5 %, else "disagrees"

defaults:
  physics: {g: 9.81, boundary: box}
  diagnostics:              # each scene switches on what it needs
    profiles: false
    hist: false
    budget: false
    dz: 1.0e-3
    z_min: 0.0
    z_max: 0.3
  control:
    t_warmup: 20.0
    t_sample: 3000.0        # the runs are cheap (~1e6 collisions/s): sample long, stop at the target
    dt_sample: 2.0e-3        # the finest interval; tau_fraction picks the interval a run needs
    tau_fraction: 0.25       # sample every 1/4 of the shortest of theta's, T_xy's and T_z's
                             # correlation times (0.5 % more variance)
    target_rel_err: 0.00195   # a run stops at its first error estimate below this: below 2e-3, the
                             # release's (6c63be2) target, whose runs stopped at 1.96e-3 to 2.00e-3
    min_t_sample: 60.0
    max_cpu_s: 120.0
    t_c: 1.0e-7
    progress_s: 30.0

precision:                  # work-precision figure and cost table (rules/precision.smk)
  theory_accuracy_quick: false   # true: 3 timing repeats instead of 7
  points_per_decade: 8      # error traces thinned to log-spaced points

scenes:
  fig1a:
    description: "Fig. 1a: T_i(z), sine drive, reflecting side walls (e_w = 1)"
    physics: {drive: sine, f: 72.648, a: 1.0e-3, N: 50, r_p: 1.18e-3, L: 2.265e-2, e_p: 0.9, e_w: 1.0}
    diagnostics: {profiles: true, budget: true}
    # profiles from 3000 s at least; then on until theta's error is below the release's (6c63be2:
    # 0.8126 +- 0.0014 in 1a, 0.5014 +- 0.0009 in 1b, i.e. >= 1.66e-3 and >= 1.70e-3 relative)
    control: {t_sample: 6000.0, min_t_sample: 3000.0, target_rel_err: 1.65e-3, max_cpu_s: 200.0}

  fig1b:
    description: "Fig. 1b: T_i(z), sine drive, dissipative side walls (e_p = e_w = 0.95)"
    physics: {drive: sine, f: 72.648, a: 1.0e-3, N: 50, r_p: 1.18e-3, L: 2.265e-2, e_p: 0.95, e_w: 0.95}
    diagnostics: {profiles: true, budget: true}
    control: {t_sample: 6000.0, min_t_sample: 3000.0, target_rel_err: 1.65e-3, max_cpu_s: 200.0}   # as fig1a

  fig2:
    description: "Fig. 2: velocity distributions in the layer 0 < z < 5 mm (fig1a system, f = 30 Hz, L = 4.8 cm)"
    physics: {drive: sine, f: 30.0, a: 1.0e-3, N: 50, r_p: 1.18e-3, L: 4.8e-2, e_p: 0.9, e_w: 1.0}
    diagnostics: {profiles: true, hist: true, hist_z_lo: 0.0, hist_z_hi: 5.0e-3, hist_v_max: 4.0, hist_bins: 200, budget: true}
    control: {t_sample: 3000.0, target_rel_err: 0.0, max_cpu_s: 200.0}

  fig3:
    description: "Fig. 3: theta = T_xy/T_z vs e_p for N = 20, 50 (fig1a geometry, e_w = 1, f matched so T_z is constant)"
    physics: {drive: sine, f: 72.648, a: 1.0e-3, N: 50, r_p: 1.18e-3, L: 2.265e-2, e_p: 0.9, e_w: 1.0}
    grid:
      e_p: [0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.93, 0.95, 0.97, 0.99]
      N: [20, 50]
    match_frequency: {ref_e_p: 0.9, ref_f: 72.648, digits: 5}
    diagnostics: {budget: true}
    # N = 20 never reaches the target. 3600 s left one theta error 5 % above the release's
    # (6c63be2, 3000 s; e_p = 0.97: 5.44e-3 against 5.19e-3); error ~ t^-1/2, so 4200 s
    control: {t_sample: 4200.0}
    theory:
      e_p: {linspace: [0.4, 1.0, 61]}

  fig3_inset:
    description: "Fig. 3 inset: theta vs local solid fraction sigma at e_p = 0.9, varying N (r_p = 1.18 mm) or r_p (N = 50)"
    physics: {drive: sine, f: 72.648, a: 1.0e-3, N: 50, r_p: 1.18e-3, L: 2.265e-2, e_p: 0.9, e_w: 1.0}
    grid:
      - N: [10, 20, 35, 50, 70, 100]
      - r_p: [0.5e-3, 0.7e-3, 0.9e-3, 1.18e-3, 1.4e-3, 1.7e-3]
    diagnostics: {profiles: true, budget: true}

  fig4:
    description: "Fig. 4: T_xy and T_z vs N, triangle drive, e_p = e_w = 0.95"
    physics: {drive: triangle, f: 30.0, a: 1.0e-3, N: 50, r_p: 1.18e-3, L: 4.8e-2, e_p: 0.95, e_w: 0.95}
    theory_models: [paper, kinetic, corrected]   # printed model, sqrt 2 variant, corrected model
    grid:
      N: [5, 10, 20, 35, 50, 70, 100, 140, 200]
    diagnostics: {budget: true, profiles: true}   # n(z): the Enskog contact values of the corrected model
    # N <= 70 never reach the target. At 3600 s, N = 10's theta error was 15 % above the release's
    # single seed (3.08e-2 against 2.68e-2; over 16 seeds 3.05e-2 against the release's 3.06e-2):
    # (3.08 / 2.68)^2 x 3600 s = 4750 s, and 5400 s for the scatter of a single estimate
    control: {t_sample: 5400.0}
    theory:
      N: {logspace: [2, 400, 80]}

# Held-out points: MD scenes the paper does not have, for the validity map
# (paper_figures/validity.pdf|png: every model's T_xy, T_z against the MD at every point). Same
# structure as `scenes:`; kept apart because they would push `snakemake -j2` (all) past ~15 min:
# measured on one core, 15 runs: ~150 CPU s of event loop, ~250-300 CPU s as jobs (target `validity`).
# No point coincides with a `scenes:` run, so these never change the paper's runs.
validity_scenes:
  validity_sine:
    description: "held out: sine drive in the Fig. 4 box (f = 30 Hz, L = 4.8 cm, e_p = e_w = 0.95); tests psi for the sine"
    physics: {drive: sine, f: 30.0, a: 1.0e-3, N: 50, r_p: 1.18e-3, L: 4.8e-2, e_p: 0.95, e_w: 0.95}
    grid:
      N: [20, 50, 100, 200]
    diagnostics: {profiles: true, budget: true}
    theory_models: [paper, kinetic, corrected]

  validity_e08:
    description: "held out: e_p = e_w = 0.8, triangle drive, Fig. 4 box (f = 30 Hz, L = 4.8 cm)"
    physics: {drive: triangle, f: 30.0, a: 1.0e-3, N: 50, r_p: 1.18e-3, L: 4.8e-2, e_p: 0.8, e_w: 0.8}
    grid:
      N: [20, 50, 100, 200]
    diagnostics: {profiles: true, budget: true}
    theory_models: [paper, kinetic, corrected]

  validity_box:
    description: "held out: smaller box and higher frequency (L = 3.2 cm, f = 40 Hz), triangle, e_p = e_w = 0.95"
    physics: {drive: triangle, f: 40.0, a: 1.0e-3, N: 50, r_p: 1.18e-3, L: 3.2e-2, e_p: 0.95, e_w: 0.95}
    grid:
      N: [20, 50, 100, 200]
    diagnostics: {profiles: true, budget: true}
    theory_models: [paper, kinetic, corrected]

  validity_dense:
    description: "held out: dense beds in the Fig. 4 box (N = 300-1000: about 0.7-2.4 monolayers, max solid fraction 0.09 at N = 500, 0.20 at N = 1000)"
    physics: {drive: triangle, f: 30.0, a: 1.0e-3, N: 500, r_p: 1.18e-3, L: 4.8e-2, e_p: 0.95, e_w: 0.95}
    grid:
      N: [300, 500, 1000]
    diagnostics: {profiles: true, budget: true}
    control: {max_cpu_s: 60.0}   # N = 1000 stops here (theta's error 3.5e-4 by then); N <= 500 reach the target
    theory_models: [paper, kinetic, corrected]

# Engine validation against exact hard-sphere results (rules/validation.smk; target `validation`):
# results/validation/<scene>.nc, paper_figures/validation.pdf|png and VALIDATION.md. Reduced units
# (sigma = 2 r_p = m = T0 = 1) for the periodic scenes, SI otherwise. Tolerances are set here,
# before the runs, and are not to be widened to make a check pass.
validation:
  elastic:      # Maxwell-Boltzmann (KS), Enskog-CS collision rate, CS pressure from the virial
    phi: [0.05, 0.1, 0.2, 0.3]
    N: 2000
    coll_per_particle: 2000.0
    warmup_per_particle: 20.0
    n_snapshots: 20
    tol_rate: 0.01
    tol_Z: 0.01
    ks_p_min: 1.0e-3
  haff:         # homogeneous cooling, replicate runs per e_p, until Haff predicts T/T0 = T_end
    e_p: [0.9, 0.95, 0.99]
    N: 2000
    phi: 0.05
    T_end: 0.2
    n_samples: 200
    n_runs: 10
    warmup_per_particle: 20.0
    tol: 0.02
    flow_max: 3.0
  gravity:      # elastic gas on a static elastic bottom, dilute (phi ~ 1e-3 at the bottom)
    N: 60
    r_p: 0.5e-3
    L: 3.0e-2
    T0: 0.3
    anisotropy: 2.0
    t_warmup: 60.0
    n_coll: 6.0e+6
    dt_sample: 2.0e-3
    dz: 2.5e-3
    z_max: 0.2
    n_batches: 32
    min_counts: 2000.0
    z_fit_min: 5.0e-3
    tol_drift: 1.0e-10
    tol_slope: 0.02
    iso_p_min: 1.0e-3
  plate:        # one elastic ball on a sine plate, f = 10 Hz
    f: 10.0
    g: 9.81
    r_p: 1.0e-3
    L: 1.0
    Gamma_stable: 0.5
    n_bounces_stable: 1000
    tol_fixed: 1.0e-9
    Gamma_unstable: 2.0
    Gamma_chaotic: [3.0, 5.0]
    h0_chaotic: 2.0e-2
    n_bounces_compare: 40
    dps: 50
    tol_t: 1.0e-6
    shadow_factor: 100.0
    floor_t: 1.0e-12
    tol_growth: 0.02
  speed:        # the standard system: elastic periodic gas at N = 32000
    N: 32000
    phi: [0.1, 0.3]
    n_coll: 5.0e+5          # per stretch, ~1 CPU s: the median of 3 is the rate to a few %
    repeats: 3
    reference_collisions_per_s: 3.7e+5

# Numerical-stability suite (rules/stability.smk, granular/stability/): stiff and extreme
# cases, each with an expected behaviour; one job per case under a wall-clock guard, then
# results/stability/summary.nc and paper_figures/STABILITY.md. Target `stability` (part of `all`).
stability:
  level: full               # quick (seconds per case) | full (each case the budget its checks need)
  # cases: [...]            # default: every case (python scripts/stability.py list)
  # wall_s: 600.0           # wall-clock guard per case (default: the case's own)
  # level quick in `all`, full in `snakemake -j2 stability_long` (STABILITY_LONG.md): G1600's 1 % gain
  # check needs 26000 s simulated (~75 CPU s); column_1d's full run holds a collapse episode of ~3e7
  # guarded pair collisions near 5.6 s simulated (~26-31 CPU s, the suite's most expensive case)
  long: [strong_shaking_G1600, column_1d]
