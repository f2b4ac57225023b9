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
    properties:
      results: {type: string, minLength: 1, description: "folder for generated data (runs, scenes, theory, logs)"}
      figures: {type: string, minLength: 1, description: "folder for the figure PDFs/PNGs and COMPARISON.md"}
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
    properties:
      min_count_frac:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        description: "profiles: hide z bins whose density is below this fraction of the maximum"
      max_rel_err:
        type: number
        exclusiveMinimum: 0
        description: "profiles: hide z bins whose T_z relative error exceeds this"
      n_sigma_agree:
        type: number
        exclusiveMinimum: 0
        description: "COMPARISON.md: |MD - theory| below this many standard errors counts as agreement"
      rel_tol_agree:
        type: number
        exclusiveMinimum: 0
        description: "COMPARISON.md: ... or below this relative deviation (model error, not noise)"
  scenes:
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z][A-Za-z0-9_]*$"}
    additionalProperties: {$ref: "#/$defs/scene"}

$defs:
  physics:
    type: object
    additionalProperties: false
    properties:
      N: {type: integer, minimum: 1}
      r_p: {type: number, exclusiveMinimum: 0}
      L: {type: number, exclusiveMinimum: 0}
      e_p: {type: number, minimum: 0, maximum: 1}
      e_w: {type: number, minimum: 0, maximum: 1}
      drive: {enum: [sine, triangle, static]}
      f: {type: number, minimum: 0}
      a: {type: number, minimum: 0}
      g: {type: number, minimum: 0}
      boundary: {enum: [box, periodic]}
  control:
    description: "RunControl fields (the seed is derived from the physics, never set here)"
    type: object
    additionalProperties: false
    properties:
      t_warmup: {type: number, minimum: 0}
      t_sample: {type: number, exclusiveMinimum: 0}
      dt_sample: {type: number, exclusiveMinimum: 0}
      target_rel_err: {type: number, minimum: 0}
      max_cpu_s: {type: number, minimum: 0}
      min_t_sample: {type: number, minimum: 0}
      t_c: {type: number, minimum: 0}
      v_stick: {type: number, minimum: 0}
      T0: {type: number, minimum: 0}
      cell_width: {type: number, minimum: 0}
      progress_s: {type: number, minimum: 0}
  diagnostics:
    type: object
    additionalProperties: false
    properties:
      profiles: {type: boolean}
      dz: {type: number, exclusiveMinimum: 0}
      z_min: {type: number}
      z_max: {type: number}
      hist: {type: boolean}
      hist_z_lo: {type: number}
      hist_z_hi: {type: number}
      hist_v_max: {type: number, exclusiveMinimum: 0}
      hist_bins: {type: integer, minimum: 1}
      budget: {type: boolean}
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
