# hearshape's recipe on CoMA: the paper's network and data, and training copies that make pi robust
# to meshes from remeshers it never saw (docs/benchmarks.md, "The paper's model on a CoMA-like family").
# The paper's own recipe is configs/coma-dense.yaml.
# hearshape fit --config configs/coma-hearshape.yaml --data.init_args.path /path/to/COMA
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
  # a second pi learns the exact spectra alone and answers the template-resolution spectra that
  # both mappers agree on; every coarser mesh keeps the robust pi's answer. Measured on the CoMA-like face:
  # full resolution below the paper's recipe, 12% to 35% more error on the copies than one robust pi
  exact_pi: true
data:
  class_path: CoMA
  init_args:
    path: data/COMA          # the official layout: <subject>/<expression>/<expression>.<frame>.ply
    frame_step: 10
    test_subject: null       # the last subject in sorted order
    discretization: CubicFEM
    k: 30
    batch_size: 16
    # hearshape's recipe (the data module's defaults, written out): pi reads, half the time, the
    # spectrum of a remeshed, jittered copy of the shape with multiplicative noise on it; the
    # copies' connectivities come in turn from quadric collapse and from isotropic remeshing
    alt_fraction: 0.5
    n_train_remeshes: 24
    train_remeshers: [hearshape, hearshape-isotropic]
    remesh_jitter: 0.3
    spectrum_noise: 0.05
    align: rigid
