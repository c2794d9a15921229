# The paper's contour setup, exactly: closed planar curves in one sampling, the spectrum of the
# region each encloses (PlanarDomain: a curve's own spectrum knows only its length), the paper's
# networks, pi trained on each curve's own spectrum only (hearshape's recipe, which also trains on
# resampled copies, is contours-hearshape.yaml).
# hearshape fit --config configs/contours.yaml
# Your own contours: --data ContourFolder --data.init_args.path outlines/ (see docs/data.md).
seed_everything: 0
trainer:
  max_steps: 3000
  check_val_every_n_epoch: 10
  log_every_n_steps: 10
  accelerator: cpu
  devices: 1
model:
  latent_dim: 30
  lr: 1.0e-3
  encoder: MLPEncoder
  decoder: MLPDecoder
  pi: MLPMapper
  rho: MLPMapper
  spectrum_transform: raw
data:
  class_path: SyntheticContours
  init_args:
    n_train: 600
    n_test: 48
    n_points: 100
    discretization: PlanarDomain
    k: 30
    batch_size: 16
    # exactly the paper's recipe: no resampled training copies, no augmentation
    n_train_resamples: false
    alt_fraction: 0.0
    n_train_remeshes: 0
    remesh_jitter: 0.0
    spectrum_noise: 0.0
