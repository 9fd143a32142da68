title: release section of config.yaml
description: >
  Release-wide settings: they reach only the aggregate rule (splits, card, Croissant,
  manifest, QA), never the per-recording jobs, so changing them rebuilds no recording.
type: object
additionalProperties: false
properties:
  name:
    type: string
    default: mmid
    description: Short dataset name (Croissant name).
  pretty_name:
    type: string
    default: Multi-Modal Indoor Dataset for Event-based Monocular Depth Estimation
    description: Human-readable title of the dataset card.
  description:
    type: string
    default: >-
      Indoor recordings of a social robot (Bender) with an Intel RealSense D435i (RGB, depth,
      IMU), an iniVation DAVIS346 (events, grey frames, IMU) and a Prophesee EVK4 (events),
      time-synchronised and spatially aligned.
    description: What the data is (dataset card and Croissant description).
  url:
    type: string
    default: https://example.org/mmid
    description: Where the dataset is published.
  license:
    type: string
    default: cc-by-4.0
    description: License identifier (Hugging Face card metadata).
  license_url:
    type: string
    default: https://creativecommons.org/licenses/by/4.0/
    description: License URL (Croissant license).
  citation:
    type: string
    default: "@misc{mmid, title={Multi-Modal Indoor Dataset for Event-based Monocular Depth Estimation by Mobile Robots}}"
    description: BibTeX citation of the dataset (card and Croissant citeAs).
  date_published:
    type: string
    default: ""
    description: ISO date of publication (Croissant datePublished); empty leaves it out. Fixed, never the build time.
  split_seed:
    type: string
    default: mmid-splits-v1
    description: Salt of the per-recording split hash; changing it reshuffles every unpinned recording.
  fractions:
    type: object
    additionalProperties: false
    properties:
      train: {type: number, minimum: 0, description: Share of train recordings.}
      val: {type: number, minimum: 0, description: Share of validation recordings.}
      test: {type: number, minimum: 0, description: Share of test recordings.}
    default: {train: 0.7, val: 0.15, test: 0.15}
    description: Split fractions (normalised), applied per environment stratum.
  fractions_by_environment:
    type: object
    additionalProperties:
      type: object
      additionalProperties: false
      properties:
        train: {type: number, minimum: 0}
        val: {type: number, minimum: 0}
        test: {type: number, minimum: 0}
    default: {}
    description: Per environment, fractions replacing the global ones for that stratum.
  exclude:
    type: array
    items: {type: string}
    uniqueItems: true
    default: []
    description: >
      Recording ids left out of the release (e.g. one that failed under --keep-going); their
      folders are removed from the release and the exclusion is recorded in manifest.json and qa.md.
  qa:
    type: object
    additionalProperties: false
    default: {min_sync_confidence: 0.5, max_calibration_error_px: 3.0, min_valid_density: 0.3}
    description: Bounds past which qa.md flags a recording.
    properties:
      min_sync_confidence:
        type: number
        default: 0.5
        description: Flag a clock whose sync evidence confidence is below this.
      max_calibration_error_px:
        type: number
        default: 3.0
        description: >-
          Flag a camera whose calibration 'after' figure named *_px exceeds this. The figure is
          the median distance from the depth edges projected into the camera to the nearest
          observed edge (Canny on the grey frame or event image), a proxy that stays around
          1-3 px on well-aligned synthetic recordings because the two edge maps differ in kind.
      min_valid_density:
        type: number
        default: 0.3
        description: Flag a camera whose mean valid-depth fraction over the samples is below this.
