# hearshape's recipe on 2D contours: the paper's networks and PlanarDomain spectra (as contours.yaml),
# pi also trained, half of the time, on the spectrum of the curve resampled by arc length to a random
# point count (the contour datasets' defaults: n_train_resamples, alt_fraction 0.5, no spectrum noise),
# for robustness to other samplings. benchmarks/contours.py measures both recipes.
# hearshape fit --config configs/contours-hearshape.yaml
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
    n_train_resamples: true
    alt_fraction: 0.5
    spectrum_noise: 0.0
