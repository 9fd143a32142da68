title: render section of config.yaml
description: >
  Event representations rendered for every sample window of every event camera, written with
  the reprojected arrays as the sample files (work/{rec}/render/{cam}/{i:06d}.npz; what they
  hold is the export section's choice). Windows are half-open [t_end - L, t_end), t_end the
  sample's depth time in the camera's clock.
type: object
additionalProperties: false
properties:
  representations:
    type: array
    items: {enum: [acc, sae, behi, tencode, eros, voxel]}
    uniqueItems: true
    minItems: 1
    default: [acc, sae, behi, tencode, eros, voxel]
    description: Representations that may be rendered, all in one pass over each camera's events; those export.representations names are rendered and stored (naming one there that is not here is an error).
  window_us:
    type: [integer, "null"]
    minimum: 1
    default: null
    description: Window length L in microseconds; null means one depth period (the median step of the depth timestamps).
  voxel_bins:
    type: integer
    minimum: 1
    default: 5
    description: Number of temporal bins B of the voxel grid.
  eros_k:
    type: integer
    minimum: 1
    default: 7
    description: EROS neighbourhood side k (odd); each event decays the k x k square around it by p^(1/k).
  eros_p:
    type: number
    exclusiveMinimum: 0
    exclusiveMaximum: 1
    default: 0.3
    description: EROS decay parameter p (0 < p < 1); d = p^(1/k).
  preview_sample:
    type: [integer, "null"]
    minimum: 0
    default: null
    description: Sample shown in the preview figure; null means the sample whose window holds the most events.
