$schema: "https://json-schema.org/draft/2020-12/schema"
title: "config.yaml of the temperature-anisotropy reproduction"
description: >
  One section per scene under `scenes`. Every object rejects unknown keys
  (additionalProperties: false), so a typo fails before any job starts.
  Physical consistency (r_p < L/2, ...) is checked afterwards, point by point,
  by granular.params.build().
type: object
additionalProperties: false
required: [scenes]
properties:
  paths:
    type: object
    additionalProperties: false
    default: {}
    properties:
      results: {type: string, minLength: 1, default: results, description: "folder for generated data (runs, scenes, theory, logs)"}
      figures: {type: string, minLength: 1, default: paper_figures, description: "folder for the figure PDFs/PNGs and COMPARISON.md"}
  defaults:
    description: "values applied to every scene before the scene's own"
    type: object
    additionalProperties: false
    properties:
      physics: {$ref: "#/$defs/physics"}
      control: {$ref: "#/$defs/control"}
      diagnostics: {$ref: "#/$defs/diagnostics"}
  plots:
    description: "settings of the plot and summary scripts"
    type: object
    additionalProperties: false
    default: {}
    properties:
      min_count_frac:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 1.0e-3
        description: "profiles: hide z bins whose density is below this fraction of the maximum"
      max_rel_err:
        type: number
        exclusiveMinimum: 0
        default: 0.1
        description: "profiles: hide z bins whose T_z relative error exceeds this"
      n_sigma_agree:
        type: number
        exclusiveMinimum: 0
        default: 3.0
        description: "COMPARISON.md: |MD - theory| below this many standard errors counts as agreement"
      rel_tol_agree:
        type: number
        exclusiveMinimum: 0
        default: 0.05
        description: "COMPARISON.md: ... or below this relative deviation (model error, not noise)"
  scenes:
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z][A-Za-z0-9_]*$"}
    additionalProperties: {$ref: "#/$defs/scene"}
  validity_scenes:
    description: >
      Held-out MD scenes (names validity_*) for the validity map (scripts/plot_validity.py):
      same structure as `scenes`, run by their own target (not part of `all`: their cost would
      push the full reproduction past ~15 minutes). No point may coincide with a `scenes` run.
    type: object
    default: {}
    propertyNames: {pattern: "^validity_[A-Za-z0-9_]+$"}
    additionalProperties: {$ref: "#/$defs/scene"}
  precision:
    description: "work-precision figure and cost table (rules/precision.smk, granular.precision)"
    type: object
    additionalProperties: false
    default: {}
    properties:
      theory_accuracy_quick: {type: boolean, default: false, description: "theory_accuracy.py --quick (3 timing repeats instead of 7)"}
      points_per_decade: {type: integer, minimum: 1, default: 8, description: "error traces are thinned to this many points per decade of CPU time"}
  validation:
    description: >
      Engine validation against exact hard-sphere results (rules/validation.smk,
      granular.validation): one optional section per scene; tolerances are fixed here, before
      the runs, and never widened to pass.
    type: object
    additionalProperties: false
    properties:
      elastic:
        description: "elastic periodic gas: Maxwell-Boltzmann, Enskog-CS collision rate, CS pressure (reduced units sigma = m = T = 1)"
        type: object
        additionalProperties: false
        required: [phi, N, coll_per_particle, warmup_per_particle, n_snapshots, tol_rate, tol_Z, ks_p_min]
        properties:
          phi: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 0.45}}
          N: {type: integer, minimum: 27}
          coll_per_particle: {type: number, exclusiveMinimum: 0, description: "pair collisions per particle sampled"}
          warmup_per_particle: {type: number, minimum: 0}
          n_snapshots: {type: integer, minimum: 1, description: "velocity snapshots pooled for the KS test"}
          tol_rate: {type: number, exclusiveMinimum: 0}
          tol_Z: {type: number, exclusiveMinimum: 0}
          ks_p_min: {type: number, exclusiveMinimum: 0, maximum: 1}
          seed: {type: integer, minimum: 0}
      haff:
        description: "homogeneous cooling against Haff's law (periodic, T0 = 1)"
        type: object
        additionalProperties: false
        required: [e_p, N, phi, T_end, n_samples, n_runs, warmup_per_particle, tol, flow_max]
        properties:
          e_p: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}}
          N: {type: integer, minimum: 27}
          phi: {type: number, exclusiveMinimum: 0, maximum: 0.45}
          T_end: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, description: "run until Haff predicts T/T0 = T_end"}
          n_samples: {type: integer, minimum: 8}
          n_runs: {type: integer, minimum: 1, description: "independent replicate runs per e_p"}
          warmup_per_particle: {type: number, minimum: 0}
          tol: {type: number, exclusiveMinimum: 0}
          flow_max: {type: number, exclusiveMinimum: 0, description: "homogeneity: max flow energy / uncorrelated value"}
          seed: {type: integer, minimum: 0}
      gravity:
        description: "elastic gas on an elastic static bottom: isotropy, exact finite-N T(z), barometric n(z), energy drift"
        type: object
        additionalProperties: false
        required: [N, r_p, L, T0, anisotropy, t_warmup, n_coll, dt_sample, dz, z_max, n_batches, min_counts,
                   z_fit_min, tol_drift, tol_slope, iso_p_min]
        properties:
          N: {type: integer, minimum: 2}
          r_p: {type: number, exclusiveMinimum: 0}
          L: {type: number, exclusiveMinimum: 0}
          T0: {type: number, exclusiveMinimum: 0}
          anisotropy: {type: number, exclusiveMinimum: 0, description: "initial T_z/T_x (uniform velocities)"}
          t_warmup: {type: number, minimum: 0}
          n_coll: {type: number, exclusiveMinimum: 0, description: "collisions (all kinds) of the run, warm-up included"}
          dt_sample: {type: number, exclusiveMinimum: 0}
          dz: {type: number, exclusiveMinimum: 0}
          z_max: {type: number, exclusiveMinimum: 0}
          n_batches: {type: integer, minimum: 2}
          min_counts: {type: number, minimum: 0, description: "profile bins with fewer particle-samples are not used"}
          z_fit_min: {type: number, minimum: 0}
          tol_drift: {type: number, exclusiveMinimum: 0}
          tol_slope: {type: number, exclusiveMinimum: 0}
          iso_p_min: {type: number, exclusiveMinimum: 0, maximum: 1}
          seed: {type: integer, minimum: 0}
      plate:
        description: "one elastic ball on a sine plate: period-1 orbits and the exact impact map (mpmath)"
        type: object
        additionalProperties: false
        required: [f, g, r_p, L, Gamma_stable, n_bounces_stable, tol_fixed, Gamma_unstable, Gamma_chaotic, h0_chaotic,
                   n_bounces_compare, dps, tol_t, shadow_factor, floor_t, tol_growth]
        properties:
          f: {type: number, exclusiveMinimum: 0}
          g: {type: number, exclusiveMinimum: 0}
          r_p: {type: number, exclusiveMinimum: 0}
          L: {type: number, exclusiveMinimum: 0}
          Gamma_stable: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
          n_bounces_stable: {type: integer, minimum: 1}
          tol_fixed: {type: number, exclusiveMinimum: 0}
          Gamma_unstable: {type: number, exclusiveMinimum: 1}
          Gamma_chaotic: {type: array, items: {type: number, exclusiveMinimum: 0}}
          h0_chaotic: {type: number, exclusiveMinimum: 0, description: "chaotic runs start at rest this high above the plate's mean [m]"}
          n_bounces_compare: {type: integer, minimum: 3}
          dps: {type: integer, minimum: 20}
          tol_t: {type: number, exclusiveMinimum: 0}
          shadow_factor: {type: number, minimum: 1}
          floor_t: {type: number, minimum: 0}
          tol_growth: {type: number, exclusiveMinimum: 0}
      speed:
        description: "collisions per CPU second of the elastic periodic gas (scripts/bench_engine.py)"
        type: object
        additionalProperties: false
        required: [N, phi, n_coll, repeats]
        properties:
          N: {type: integer, minimum: 27}
          phi: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0, maximum: 0.45}}
          n_coll: {type: number, exclusiveMinimum: 0}
          repeats: {type: integer, minimum: 1}
          reference_collisions_per_s: {type: number, exclusiveMinimum: 0}
  stability:
    description: "numerical-stability suite (rules/stability.smk, granular.stability): one job per case"
    type: object
    additionalProperties: false
    properties:
      level: {enum: [quick, full], default: full, description: "quick: seconds per case (tests); full: the scene (minutes)"}
      cases:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string, pattern: "^[A-Za-z0-9_.]+$"}
        description: "case names (default: all; `python scripts/stability.py list`); unknown names fail at parse time"
      wall_s: {type: number, exclusiveMinimum: 0, description: "wall-clock guard per case [s] (default: the case's own)"}
      long:
        type: array
        uniqueItems: true
        items: {type: string, pattern: "^[A-Za-z0-9_.]+$"}
        description: "cases whose full-level claim needs a long run: level quick inside `all`, `level` in the target stability_long (STABILITY_LONG.md)"

$defs:
  physics:
    type: object
    additionalProperties: false
    properties:
      N: {type: integer, minimum: 1, description: "number of particles [1] (default 50)"}
      r_p: {type: number, exclusiveMinimum: 0, description: "particle radius [m] (default 0.00118)"}
      L: {type: number, exclusiveMinimum: 0, description: "side length of the square container bottom [m] (default 0.02265)"}
      e_p: {type: number, minimum: 0, maximum: 1, description: "particle-particle normal restitution coefficient [1] (default 0.9)"}
      e_w: {type: number, minimum: 0, maximum: 1, description: "particle-side-wall normal restitution coefficient [1] (default 1.0)"}
      drive: {enum: [sine, triangle, static], description: "plate motion (default sine)"}
      f: {type: number, minimum: 0, description: "drive frequency [Hz] (default 72.648)"}
      a: {type: number, minimum: 0, description: "drive amplitude [m] (default 0.001)"}
      g: {type: number, minimum: 0, description: "gravitational acceleration [m s-2] (default 9.81)"}
      boundary: {enum: [box, periodic], description: "box: plate, side walls, open top; periodic: cube of side L, no gravity (default box)"}
  control:
    description: "RunControl fields (the seed is derived from the physics, never set here)"
    type: object
    additionalProperties: false
    properties:
      t_warmup: {type: number, minimum: 0, description: "discarded before sampling [s] (default 20.0)"}
      t_sample: {type: number, exclusiveMinimum: 0, description: "maximum sampling time (the simulated-time budget) [s] (default 200.0)"}
      dt_sample: {type: number, exclusiveMinimum: 0, description: "interval between state samples; with tau_fraction > 0 the finest [s] (default 0.001)"}
      tau_fraction:
        description: "> 0: sample every tau_fraction x the shortest correlation time of theta, T_xy and T_z measured in the warm-up, within dt_sample .. t_sample / 4096 (profiles and histograms: ticks in between, at most tau_fraction x a particle's time between collisions apart); 0: every dt_sample [1] (default 0.0)"
        type: number
        minimum: 0
        maximum: 1
      target_rel_err: {type: number, minimum: 0, description: "stop once theta's relative error is below this (0 = off) [1] (default 0.0)"}
      max_cpu_s: {type: number, minimum: 0, description: "CPU budget of the event loop (0 = none) [s] (default 0.0)"}
      min_t_sample: {type: number, minimum: 0, description: "never stop on target before this much sampling [s] (default 0.0)"}
      t_c: {type: number, minimum: 0, description: "TC collapse guard: a collision within t_c of a particle's previous collision is elastic (0 = off) [s] (default 1e-07)"}
      v_stick: {type: number, minimum: 0, description: "sticking guard: minimum separation speed after a plate collision (0 = off) [m s-1] (default 1e-06)"}
      T0: {type: number, minimum: 0, description: "initial temperature (0 = automatic) [m2 s-2] (default 0.0)"}
      cell_width: {type: number, minimum: 0, description: "cell-list cell width (0 = automatic, and a one-column box's layers are re-cut after the warm-up; >= 2 r_p is enforced) [m] (default 0.0)"}
      progress_s: {type: number, minimum: 0, description: "wall-clock seconds between progress lines (0 = silent) [s] (default 30.0)"}
  diagnostics:
    type: object
    additionalProperties: false
    properties:
      profiles: {type: boolean, description: "measure n(z), T_i(z), T_i_down(z) (default True)"}
      dz: {type: number, exclusiveMinimum: 0, description: "profile bin width [m] (default 0.0005)"}
      z_min: {type: number, description: "profile bottom (particle centres) [m] (default 0.0)"}
      z_max: {type: number, description: "profile top (particle centres) [m] (default 0.03)"}
      hist: {type: boolean, description: "velocity histograms in a layer (default False)"}
      hist_z_lo: {type: number, description: "histogram layer bottom [m] (default 0.0)"}
      hist_z_hi: {type: number, description: "histogram layer top [m] (default 0.005)"}
      hist_v_max: {type: number, exclusiveMinimum: 0, description: "histogram velocity range: -hist_v_max .. hist_v_max [m s-1] (default 1.0)"}
      hist_bins: {type: integer, minimum: 1, description: "histogram bins [1] (default 100)"}
      budget: {type: boolean, description: "energy fluxes Q_in, Q_pp, Q_w, Q_z from the events (default True)"}
  axis:
    description: "grid axis: explicit values, or {linspace|logspace: [lo, hi, n]}"
    oneOf:
      - type: array
        minItems: 1
        items: {type: [number, string]}
      - type: object
        additionalProperties: false
        minProperties: 1
        maxProperties: 1
        properties:
          linspace: {$ref: "#/$defs/range"}
          logspace: {$ref: "#/$defs/range"}
  range:
    type: array
    prefixItems: [{type: number}, {type: number}, {type: integer, minimum: 1}]
    minItems: 3
    maxItems: 3
  axes:
    type: object
    additionalProperties: false
    properties:
      N: {$ref: "#/$defs/axis"}
      r_p: {$ref: "#/$defs/axis"}
      L: {$ref: "#/$defs/axis"}
      e_p: {$ref: "#/$defs/axis"}
      e_w: {$ref: "#/$defs/axis"}
      drive: {$ref: "#/$defs/axis"}
      f: {$ref: "#/$defs/axis"}
      a: {$ref: "#/$defs/axis"}
      g: {$ref: "#/$defs/axis"}
  scene:
    type: object
    additionalProperties: false
    properties:
      description: {type: string}
      physics: {$ref: "#/$defs/physics"}
      grid:
        description: "axes expanded as a product; a list of such mappings is their union"
        oneOf:
          - {$ref: "#/$defs/axes"}
          - type: array
            minItems: 1
            items: {$ref: "#/$defs/axes"}
      match_frequency:
        description: "set f per point so the predicted T_z equals that of (ref_e_p, ref_f)"
        type: object
        additionalProperties: false
        required: [ref_e_p, ref_f]
        properties:
          ref_e_p: {type: number, minimum: 0, maximum: 1}
          ref_f: {type: number, exclusiveMinimum: 0}
          digits: {type: integer, minimum: 2, maximum: 6}
      diagnostics: {$ref: "#/$defs/diagnostics"}
      control: {$ref: "#/$defs/control"}
      theory:
        description: "theory grid overrides (default: the scene's MD grid)"
        $ref: "#/$defs/axes"
      theory_models:
        description: >
          models the theory rule solves on the scene's grid (granular.theory.theory_grid models=;
          default: [paper], granular.workflow.Scene):
          paper (eqs. as printed), kinetic (eq. 13 times sqrt 2), corrected (granular.theory.CORRECTIONS;
          with it the file also holds the ablation steps paper+c1, paper+c1+c2, ...)
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [paper, kinetic, corrected]}
      theory_corrections:
        description: >
          the corrections of the corrected model, in order (a subset of granular.theory.CORRECTIONS;
          default: all of them; `python scripts/theory.py --list-corrections`)
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [kinetic_flux, plate_momentum, accessible_area, contact_cut, wall_momentum, enskog]}
