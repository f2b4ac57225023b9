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
  control: {t_warmup: 1.0, t_sample: 4.0, dt_sample: 2.0e-3, target_rel_err: 0.0, min_t_sample: 0.0,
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
    grid: {N: [5, 10, 20]}
    diagnostics: {budget: true}
    theory: {N: {logspace: [2, 40, 12]}}
