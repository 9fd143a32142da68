$schema: "https://json-schema.org/draft/2020-12/schema"
title: mmid release configuration (config.yaml)
description: >
  Top-level settings of a release. Each stage's section is validated by its own schema in
  mmid/schemas/config/<section>.schema.yaml, merged in by mmid.config.
type: object
additionalProperties: false
properties:
  version:
    type: string
    pattern: "^[0-9A-Za-z][0-9A-Za-z._-]*$"
    default: "0.1.0"
    description: Release version; the release is written to <release_dir>/<version>/.
  sequences:
    type: string
    default: sequences.tsv
    description: The sequence sheet, one row per recording.
  calibration:
    type: string
    default: calibration/rig.yaml
    description: The rig description (intrinsics and physical offsets).
  work_dir:
    type: string
    default: work
    description: Where per-recording intermediates go.
  release_dir:
    type: string
    default: release
    description: Where releases go.
  cameras:
    type: array
    items: {enum: [davis, evk4]}
    minItems: 1
    uniqueItems: true
    default: [davis, evk4]
    description: Event cameras processed into aligned samples.
