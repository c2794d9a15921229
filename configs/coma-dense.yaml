# The paper's CoMA setup: eyeless faces (3931 vertices), every 10th frame, the last subject held out,
# 30 cubic FEM eigenvalues, the MLP autoencoder with pi and rho, Adam 1e-4, batch 16, ~2000 epochs.
# hearshape fit --config configs/coma-dense.yaml --data.init_args.path /path/to/COMA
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
  encoder: MLPEncoder
  decoder: MLPDecoder
  pi: MLPMapper
  rho: MLPMapper
  spectrum_transform: raw
data:
  class_path: CoMA
  init_args:
    path: data/COMA          # the official layout: <subject>/<expression>/<expression>.<frame>.ply
    frame_step: 10
    test_subject: null       # the last subject in sorted order
    discretization: CubicFEM
    k: 30
    batch_size: 16
    # exactly the paper's recipe: no remeshed training copies, no alignment, no augmentation
    # (hearshape's own recipe, which generalizes to other remeshers, is the *-hearshape configs)
    alt_fraction: 0.0
    n_train_remeshes: 0
    remesh_jitter: 0.0
    spectrum_noise: 0.0
    align: none
