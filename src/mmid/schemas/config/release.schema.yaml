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
      An excluded recording also leaves its rig session: the session's drift and calibration
      are pooled over the others, which a recording refused by sync or calibration no longer
      blocks.
  qa:
    type: object
    additionalProperties: false
    default: {min_sync_confidence: 0.5, max_clock_error_us: {davis: 200.0, evk4: 1000.0},
              max_alignment_px: {davis: 3.0, evk4: 2.5}, min_valid_density: 0.3}
    description: Bounds past which qa.md flags a recording.
    properties:
      min_sync_confidence:
        type: number
        default: 0.5
        description: Flag a clock whose sync evidence confidence is below this.
      max_clock_error_us:
        type: object
        additionalProperties: {type: number, exclusiveMinimum: 0}
        default: {davis: 200.0, evk4: 1000.0}
        description: >-
          Per clock, the error (us) its mapping must stay within anywhere in the recording.
          Flagged: a mapping further than this from the line its evidence measured (at the ends
          of the windows' span), or a stated 1-sigma uncertainty at the recording's ends above
          half of it.
      max_alignment_px:
        type: object
        additionalProperties: {type: number, exclusiveMinimum: 0}
        default: {davis: 3.0, evk4: 2.5}
        description: >-
          Per camera, the residual misalignment (px) flagged: the shift that brings the
          reprojected depth edges of the released samples closest to the pixels whose events
          came last (mmid.release.alignment). It moves one for one with a misalignment, but
          the events' lag and the scene leave it up to 2.3 px (DAVIS) / 1.3 px (EVK4) off the
          truth on the demo rows, whose true depth-edge errors are at most 0.26 / 0.68 px
          (benchmarks/history/release_qa.md); the defaults are the truth's bounds at the
          demo's resolution (0.5 / 1 px) plus that, so the page catches a misalignment of
          about 0.5 deg and more, not the truth's 0.1 deg. The calibration's own edge distance
          is shown, not judged: its level depends on how many silhouettes show as edges (the
          dim corridor reads 4.7 px at 0.26 px of true depth-edge error).
      min_valid_density:
        type: number
        default: 0.3
        description: Flag a camera whose mean valid-depth fraction over the samples is below this.
