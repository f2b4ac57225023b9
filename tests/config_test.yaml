# Tiny version of config.yaml: every scene and figure, runs of a few simulated seconds.
# The whole workflow runs in well under 3 minutes on 2 cores:
#   snakemake -j2 --configfile tests/config_test.yaml --replace-workflow-config
# (--replace-workflow-config: use this file INSTEAD of config.yaml, not merged into it.)
paths:
  results: results/test
  figures: results/test/paper_figures

plots: {min_count_frac: 1.0e-2, max_rel_err: 0.5, n_sigma_agree: 3.0, rel_tol_agree: 0.1}

defaults:
  physics: {g: 9.81, boundary: box}
  diagnostics: {profiles: false, hist: false, budget: false, dz: 5.0e-3, z_min: 0.0, z_max: 0.3}
  control: {t_warmup: 1.0, t_sample: 4.0, dt_sample: 2.0e-3, tau_fraction: 0.25, target_rel_err: 0.0, min_t_sample: 0.0,
            max_cpu_s: 5.0, progress_s: 5.0}

scenes:
  fig1a:
    physics: {drive: sine, f: 72.648, a: 1.0e-3, N: 10, r_p: 1.18e-3, L: 2.265e-2, e_p: 0.9, e_w: 1.0}
    diagnostics: {profiles: true, budget: true}
  fig1b:
    physics: {drive: sine, f: 72.648, a: 1.0e-3, N: 10, r_p: 1.18e-3, L: 2.265e-2, e_p: 0.95, e_w: 0.95}
    diagnostics: {profiles: true, budget: true}
  fig2:
    physics: {drive: sine, f: 30.0, a: 1.0e-3, N: 10, r_p: 1.18e-3, L: 4.8e-2, e_p: 0.9, e_w: 1.0}
    diagnostics: {profiles: true, hist: true, hist_z_lo: 0.0, hist_z_hi: 5.0e-3, hist_v_max: 4.0, hist_bins: 40, budget: true}
  fig3:
    physics: {drive: sine, f: 72.648, a: 1.0e-3, N: 10, r_p: 1.18e-3, L: 2.265e-2, e_p: 0.9, e_w: 1.0}
    grid: {e_p: [0.7, 0.9], N: [5, 10]}
    match_frequency: {ref_e_p: 0.9, ref_f: 72.648, digits: 5}
    diagnostics: {budget: true}
    theory: {e_p: {linspace: [0.5, 1.0, 11]}}
  fig3_inset:
    physics: {drive: sine, f: 72.648, a: 1.0e-3, N: 10, r_p: 1.18e-3, L: 2.265e-2, e_p: 0.9, e_w: 1.0}
    grid:
      - N: [5, 10]
      - r_p: [1.0e-3, 1.18e-3]
    diagnostics: {profiles: true, budget: true}
  fig4:
    physics: {drive: triangle, f: 30.0, a: 1.0e-3, N: 10, r_p: 1.18e-3, L: 4.8e-2, e_p: 0.95, e_w: 0.95}
    theory_models: [paper, kinetic, corrected]
    grid: {N: [5, 10, 20]}
    diagnostics: {budget: true, profiles: true}
    theory: {N: {logspace: [2, 40, 12]}}

# work-precision figure and cost table (rules/precision.smk): quick timings
precision: {theory_accuracy_quick: true}

# tiny engine validation (rules/validation.smk): same tolerances as config.yaml, little statistics
validation:
  elastic: {phi: [0.1, 0.3], N: 500, coll_per_particle: 100.0, warmup_per_particle: 10.0, n_snapshots: 5,
            tol_rate: 0.01, tol_Z: 0.01, ks_p_min: 1.0e-3}
  haff: {e_p: [0.9], N: 500, phi: 0.05, T_end: 0.3, n_samples: 40, n_runs: 2, warmup_per_particle: 10.0,
         tol: 0.02, flow_max: 3.0}
  gravity: {N: 30, r_p: 0.5e-3, L: 3.0e-2, T0: 0.3, anisotropy: 2.0, t_warmup: 5.0, n_coll: 1.0e+5,
            dt_sample: 2.0e-3, dz: 5.0e-3, z_max: 0.2, n_batches: 16, min_counts: 500.0, z_fit_min: 5.0e-3,
            tol_drift: 1.0e-10, tol_slope: 0.02, iso_p_min: 1.0e-3}
  plate: {f: 10.0, g: 9.81, r_p: 1.0e-3, L: 1.0, Gamma_stable: 0.5, n_bounces_stable: 50, tol_fixed: 1.0e-9,
          Gamma_unstable: 2.0, Gamma_chaotic: [3.0], h0_chaotic: 2.0e-2, n_bounces_compare: 20, dps: 30,
          tol_t: 1.0e-6, shadow_factor: 100.0, floor_t: 1.0e-12, tol_growth: 0.02}
  speed: {N: 1000, phi: [0.1], n_coll: 2.0e+4, repeats: 1}

# tiny stability suite (rules/stability.smk): a few cheap cases at the quick level
stability:
  level: quick
  cases: [tall_flight_static, single_static_elastic, collapse_hcs_ep0.5, theory_theta_ep, cli_restitution,
          long_elastic]
