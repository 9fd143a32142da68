# The software of every rule: Python 3.11 with the project's pinned dependencies and the
# package itself. Used by `snakemake --use-conda` (e.g. on a cluster); the default build uses
# the virtual environment that `make release` creates from the same lock file.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r ../../requirements.lock
      - -e ../..
