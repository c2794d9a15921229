# The embedded default: deformed spheres generated in code, cubic FEM spectra, the paper's networks.
# hearshape fit --config configs/synthetic.yaml
seed_everything: 0
trainer:
  max_steps: 2000
  check_val_every_n_epoch: 10
  log_every_n_steps: 10
  accelerator: cpu
  devices: 1
model:
  latent_dim: 30
  lr: 1.0e-3            # with centred vertices (the model subtracts the training mean shape); the paper's 1e-4 is slower
  encoder: MLPEncoder
  decoder: MLPDecoder
  pi: MLPMapper
  rho: MLPMapper
  spectrum_transform: raw
data:
  class_path: SyntheticShapes
  init_args:
    n_train: 600
    n_test: 48
    discretization: CubicFEM
    k: 30
    batch_size: 16
