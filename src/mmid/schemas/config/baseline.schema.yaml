title: baseline section of config.yaml
description: >
  The CycleGAN baseline (dataset paper, section IV) trained per input modality and event camera
  on the release's train split and reported as the protocol says. The defaults are a tiny model
  that trains the demo release on a CPU in minutes; config/baseline_full.yaml carries the
  paper's Table III settings at full size, and its protocol, for a GPU.
type: object
additionalProperties: false
properties:
  protocol:
    enum: [best_on_val, paper]
    default: best_on_val
    description: >
      How results are reported. paper: as the dataset paper's Tables IV and V, the final
      epoch's generator on the val split (the paper's run also trains as its Table III: 100
      epochs, batch 8, Adam 2e-4; config/baseline_full.yaml). best_on_val: the epoch chosen on
      the val split by select_metric, reported on the test split (the last epoch where val is
      empty). Every results table states the protocol, the split, the epochs and the seed, and
      whether the run is reduced from the paper's.
  modalities:
    type: array
    items: {enum: [rgb, acc, behi, sae, tencode, eros, voxel]}
    minItems: 1
    uniqueItems: true
    default: [rgb, acc, behi, sae, tencode, eros, voxel]
    description: Input modalities, one model each (rgb is the RGB frame reprojected into the event camera).
  cameras:
    type: [array, "null"]
    items: {enum: [davis, evk4]}
    default: null
    description: Event cameras to train on; null means the config's top-level cameras.
  epochs:
    type: integer
    minimum: 1
    default: 3
    description: Training epochs per model (the paper uses 100).
  batch_size:
    type: integer
    minimum: 1
    default: 4
    description: Samples per batch (the paper uses 8).
  train_every:
    type: integer
    minimum: 1
    default: 3
    description: >
      Train on every n-th sample of each train recording (samples 1/30 s apart are nearly
      alike; the demo keeps its CPU time down with 3). Val and test always use every sample.
  lr_g:
    type: number
    exclusiveMinimum: 0
    default: 0.0002
    description: Adam learning rate of the generators.
  lr_d:
    type: number
    exclusiveMinimum: 0
    default: 0.0002
    description: Adam learning rate of the discriminators.
  beta1:
    type: number
    minimum: 0
    maximum: 1
    default: 0.5
    description: Adam beta1.
  beta2:
    type: number
    minimum: 0
    maximum: 1
    default: 0.999
    description: Adam beta2.
  lambda_cyc:
    type: number
    minimum: 0
    default: 10.0
    description: Weight of the cycle-consistency L1 (the reference's lambda_A = lambda_B).
  lambda_id:
    type: number
    minimum: 0
    default: 0.5
    description: Identity weight relative to lambda_cyc (the reference's lambda_identity; the identity L1 weighs lambda_cyc * lambda_id).
  identity_mismatch:
    enum: [map, skip]
    default: map
    description: >
      Identity loss when the input has C != 1 channels (rgb, tencode, voxel): map (depth
      repeated to C channels for G_H->Z, the input averaged to 1 channel for G_Z->H) or skip
      (no identity term, as the reference requires equal channel counts).
  ngf:
    type: integer
    minimum: 1
    default: 8
    description: Generator filters in the first layer (the reference uses 64).
  ndf:
    type: integer
    minimum: 1
    default: 8
    description: Discriminator filters in the first layer (the reference uses 64).
  n_blocks:
    type: integer
    minimum: 0
    default: 2
    description: Residual blocks of the ResNet generator (the reference uses 9).
  n_layers_d:
    type: integer
    minimum: 1
    default: 3
    description: Stride-2 layers of the PatchGAN discriminator (3 gives 70x70 patches).
  pool_size:
    type: integer
    minimum: 0
    default: 50
    description: History pool of generated images per discriminator (0 disables it).
  width:
    type: integer
    minimum: 16
    multipleOf: 4
    default: 64
    description: Model input width in pixels (samples are resized).
  height:
    type: integer
    minimum: 16
    multipleOf: 4
    default: 48
    description: Model input height in pixels (samples are resized).
  d_max:
    type: number
    exclusiveMinimum: 0
    default: 10.0
    description: Depth normalization range in metres (depth clipped to [0, d_max] and divided by d_max).
  min_depth:
    type: number
    exclusiveMinimum: 0
    default: 0.1
    description: Lower clip of predictions, and least ground truth counted, for the metric-set in metres.
  cutoffs:
    type: array
    items: {type: number, exclusiveMinimum: 0}
    minItems: 1
    default: [2.0, 4.0, 8.0]
    description: Cut-off depths (m) of the average absolute error (indoor defaults).
  select_metric:
    enum: [rmse, mse, mae, abs_rel, si_log, rmse_m, psnr, ssim, ncc, delta1]
    default: rmse
    description: >
      Val-split metric, logged per epoch (training.csv); under best_on_val it chooses the
      epoch whose generator is evaluated on test.
  seed:
    type: integer
    minimum: 0
    default: 0
    description: Seed of the initialisation, batch order and history pools.
  threads:
    type: integer
    minimum: 1
    default: 1
    description: >
      CPU threads for torch, fixed so the results do not depend on the machine. One is the
      fastest for the demo's tiny networks, and several are far slower on a busy machine
      (benchmarks/history/baseline.md).
  workers:
    type: integer
    minimum: 0
    default: 0
    description: >
      DataLoader worker processes that read and resize the samples (0 reads them in the
      baseline's own process). The results are the same bytes for any count; the rule
      declares threads + workers.
  device:
    enum: [auto, cpu, cuda]
    default: auto
    description: auto uses CUDA when present, else the CPU.
  work_dir:
    type: [string, "null"]
    default: null
    description: Checkpoints folder (one subfolder per camera and modality); null means <top-level work_dir>/baseline in the workflow and work/baseline for the command line.
