# The paper's ShapeNet setup: watertight meshes of several categories (airplanes, boats, screens,
# chairs; remeshed to at most 10k vertices), point-cloud model only: PointNet reads 500 surface
# points, the decoder gives 2048, Chamfer reconstruction; each mesh's own cubic FEM spectrum.
# hearshape fit --config configs/shapenet-pointnet.yaml --data.init_args.path /path/to/shapenet_watertight
seed_everything: 0
trainer:
  max_epochs: 2000
  check_val_every_n_epoch: 20
  log_every_n_steps: 50
  accelerator: auto
  devices: 1
model:
  latent_dim: 30
  lr: 1.0e-4
  encoder: PointNetEncoder
  decoder: MLPDecoder
  pi: MLPMapper
  rho: MLPMapper
  spectrum_transform: raw
data:
  class_path: ShapeNet
  init_args:
    path: data/shapenet      # <category>/<mesh files>, or a flat folder
    categories: null         # every category folder
    n_points: 500
    n_target: 2048
    test_fraction: 0.1
    discretization: CubicFEM
    k: 30
    batch_size: 16
    # exactly the paper's recipe (its meshes have many connectivities, so there are no remeshed
    # copies to train on anyway): each shape's own spectrum
    alt_fraction: 0.0
    n_train_remeshes: 0
    remesh_jitter: 0.0
    spectrum_noise: 0.0
