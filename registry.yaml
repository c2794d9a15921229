# hearshape's registry of named configurations. Data, not wiring: each preset's `config` is a valid
# `--config` for its `command`, written in LightningCLI's class_path / init_args form, and
# `hearshape spectrum --preset NAME FILE...` uses one. tests/test_docs.py parses and instantiates
# every preset with the CLI's own parser. Trained models will be listed under `models` (name, file,
# sha256, discretization, k, dataset).
presets:
  paper-cubic-k30:
    command: spectrum
    summary: the paper's spectra - 30 eigenvalues of cubic FEM, no normalization
    config:
      discretization:
        class_path: CubicFEM
      k: 30
      normalize: none
  cubic-k30-area:
    command: spectrum
    summary: cubic FEM, multiplied by the surface area (scale-invariant)
    config:
      discretization:
        class_path: CubicFEM
      k: 30
      normalize: area
  linear-consistent-k30:
    command: spectrum
    summary: the linear FEM baseline with consistent mass
    config:
      discretization:
        class_path: LinearFEM
        init_args:
          mass: consistent
      k: 30
  linear-lumped-k30:
    command: spectrum
    summary: linear FEM with lumped mass, as LaPy's Solver(lump=True) and ShapeDNA
    config:
      discretization:
        class_path: LinearFEM
        init_args:
          mass: lumped
      k: 30
  nonmanifold-tufted-k30:
    command: spectrum
    summary: linear FEM on the tufted cover, for non-manifold meshes
    config:
      discretization:
        class_path: LinearFEM
        init_args:
          nonmanifold: tufted
      k: 30
  point-cloud-k30:
    command: spectrum
    summary: the point-cloud Laplacian with 30 neighbours
    config:
      discretization:
        class_path: PointCloudLaplacian
        init_args:
          n_neighbors: 30
      k: 30
  contour-cubic-k30:
    command: spectrum
    summary: closed 2D contours with cubic 1D elements
    config:
      discretization:
        class_path: ContourLaplacian
        init_args:
          order: 3
      k: 30
models: {}
