# Conda mirror of envs/requirements.txt for `snakemake --sdm conda` (same exact versions, from pip,
# so both routes install identical packages). Kept consistent by tests/test_workflow.py.
name: granular-anisotropy
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - pip:
      - snakemake==9.27.1
      - snakemake-executor-plugin-slurm==2.8.0
      - snakemake-executor-plugin-slurm-jobstep==0.6.1
      - throttler==1.2.3
      - numpy==2.4.6
      - scipy==1.17.1
      - numba==0.68.1
      - llvmlite==0.50.0
      - xarray==2026.9.0
      - netCDF4==1.7.5.1.post1
      - cftime==1.6.6.1
      - matplotlib==3.11.2
      - pandas==3.1.2
      - pytest==9.0.3
      - pyyaml==6.0.3
      - jsonschema==4.26.0
      - mpmath==1.3.0
