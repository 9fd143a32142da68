title: reproject section of config.yaml
description: >
  Reprojection of D435i depth and RGB into each event camera (mmid.reproject): z-buffered
  forward splatting of depth (nearest surface wins, holes stay invalid), RGB sampled back from
  the colour camera with an occlusion test. The defaults mirror mmid.reproject.DEFAULTS.
type: object
additionalProperties: false
properties:
  splat_margin:
    type: number
    minimum: 0
    maximum: 1
    default: 0.1
    description: >
      Relative growth of each source pixel's footprint in the target (footprint = target
      pixels per source pixel, scaled by the depth change) so a surface leaves no pinholes.
  occlusion_rel:
    type: number
    minimum: 0
    default: 0.03
    description: >
      A target point further from the colour camera than the depth it sees there by more than
      this fraction (plus occlusion_abs_m) is hidden from it: its RGB stays 0.
  occlusion_abs_m:
    type: number
    minimum: 0
    default: 0.02
    description: Absolute part (metres) of the RGB occlusion tolerance.
  rgb:
    type: boolean
    default: true
    description: Reproject RGB as well (rgb.npy is all zeros when false).
