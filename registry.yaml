# hearshape's registry of named configurations. Data, not wiring: each preset's `config` is a valid
# `--config` for its `command`, written in LightningCLI's class_path / init_args form, and
# `hearshape spectrum --preset NAME FILE...` uses one. A training preset's `config` names a file of
# configs/ (relative to this file): `hearshape fit --preset coma-dense --data.init_args.path ...`.
# tests/test_docs.py parses every spectrum preset with the CLI's own parser, and
# tests/test_training_cli.py runs a fast_dev_run of every training preset. Trained models are listed
# under `models` (file, sha256, dataset, discretization, k); `hearshape register` adds one.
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
  synthetic:
    command: fit
    summary: the embedded default - deformed spheres generated in code, dense and PointNet models
    config: configs/synthetic.yaml
  contours:
    command: fit
    summary: the paper's 2D contour setup, exactly - closed planar curves in one sampling, PlanarDomain spectra (the enclosed region), the paper's networks, no resampled copies
    config: configs/contours.yaml
  contours-hearshape:
    command: fit
    summary: hearshape's recipe on 2D contours - as contours, pi also trained on resampled copies' spectra
    config: configs/contours-hearshape.yaml
  coma-dense:
    command: fit
    summary: the paper's CoMA setup, exactly - eyeless faces, every 10th frame, held-out subject, MLP autoencoder, no remeshed copies
    config: configs/coma-dense.yaml
  coma-hearshape:
    command: fit
    summary: hearshape's recipe on CoMA - the paper's network, training copies that generalize to other remeshers
    config: configs/coma-hearshape.yaml
  coma-pointnet:
    command: fit
    summary: the paper's CoMA point-cloud model - PointNet on 20% of the vertices, Chamfer loss
    config: configs/coma-pointnet.yaml
  smal-dense:
    command: fit
    summary: the paper's SMAL setup, exactly - 4430 animals of 5 families from a SMAL model file, MLP autoencoder, no remeshed copies
    config: configs/smal-dense.yaml
  smal-hearshape:
    command: fit
    summary: hearshape's recipe on SMAL - the paper's network, training copies that generalize to other remeshers
    config: configs/smal-hearshape.yaml
  smal-pointnet:
    command: fit
    summary: the paper's SMAL point-cloud model - PointNet on 20% of the vertices, Chamfer loss
    config: configs/smal-pointnet.yaml
  shapenet-pointnet:
    command: fit
    summary: the paper's ShapeNet setup - meshes of many connectivities, PointNet on 500 points
    config: configs/shapenet-pointnet.yaml
models: {}
