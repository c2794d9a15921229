# The paper's SMAL setup: 4430 animals of 5 families sampled from the SMAL model, random poses,
# 30 cubic FEM eigenvalues, the MLP autoencoder with pi and rho, Adam 1e-4, batch 16.
# hearshape fit --config configs/smal-dense.yaml \
#   --data.init_args.model_path /path/to/smal_CVPR2017.pkl --data.init_args.data_path /path/to/smal_CVPR2017_data.pkl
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
  class_path: SMAL
  init_args:
    model_path: data/smal/smal_CVPR2017.pkl
    data_path: data/smal/smal_CVPR2017_data.pkl
    n_shapes: 4430
    pose_std: 0.2
    test_fraction: 0.1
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
