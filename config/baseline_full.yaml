# The baseline at full size for the real dataset, on a GPU: the dataset paper's protocol
# (Table III's training, Tables IV and V's reporting) with the CycleGAN reference's
# architecture. Use it on top of config.yaml:
#   snakemake --cores 12 --configfile config/baseline_full.yaml release
# (Snakemake merges this section into config.yaml's; every other key is left as it is), or on
# a built release alone, its tables in baseline-paper/tables.md:
#   mmid baseline release/0.1.0 baseline-paper --config config/baseline_full.yaml
baseline:
  # Reported as Tables IV and V: the final epoch's generator on the val split.
  protocol: paper
  # Table III: 100 epochs, batch 8, Adam 2e-4 for G and D, beta1 0.5, beta2 0.999.
  epochs: 100
  batch_size: 8
  train_every: 1
  lr_g: 0.0002
  lr_d: 0.0002
  beta1: 0.5
  beta2: 0.999
  # The reference's loss weights (lambda_A = lambda_B = 10, lambda_identity = 0.5).
  lambda_cyc: 10.0
  lambda_id: 0.5
  identity_mismatch: map
  # The reference's networks: resnet_9blocks with ngf 64, the 70x70 PatchGAN with ndf 64,
  # a history pool of 50 images per discriminator.
  ngf: 64
  ndf: 64
  n_blocks: 9
  n_layers_d: 3
  pool_size: 50
  # Model resolution: 256x192 keeps the DAVIS346's 4:3 aspect (346x260); EVK4 samples
  # (16:9) are resized to it as well.
  width: 256
  height: 192
  modalities: [rgb, acc, behi, sae, tencode, eros, voxel]
  # Indoor depth: the D435i's useful range; cut-offs of the average error at 2, 4 and 8 m.
  d_max: 10.0
  min_depth: 0.1
  cutoffs: [2.0, 4.0, 8.0]
  select_metric: rmse
  seed: 0
  threads: 8
  workers: 4
  device: cuda
