$schema: "https://json-schema.org/draft/2020-12/schema"
description: >-
  Configuration of the expression-analogy workflow. Every key's default lives
  here and only here; config/README.md is generated from this file
  (python workflow/scripts/config_readme.py) and a test keeps the two in step.
type: object
additionalProperties: false
properties:
  inputs:
    enum: [folders, demo, ict_capture, ict_evaluation, london_evaluation, ict_photos]
    default: demo
    description: >-
      where captures and targets come from: `folders` (your `captures_dir` and
      `targets_dir`, read and never written), or a set the workflow builds
      into a folder of its own first: `demo` (the synthetic demo, into `demo/`),
      `ict_capture` (a 300-frame ICT FaceKit performance onto two identities,
      into `ict/`), `ict_evaluation` (ICT FaceKit actors, targets and their known
      answers, into `evaluation/`), `london_evaluation` (London Set photos, into
      `london/`), `ict_photos` (ICT FaceKit heads rendered as photos, each
      person's expressions the answer for another's, into `ict_photos/`)
  captures_dir:
    type: string
    minLength: 1
    description: >-
      with `inputs: folders`: the folder of capture folders
      (`<name>/neutral.<ext>`, `<name>/frames/*.<ext>`, `<name>/landmarks.json`)
  targets_dir:
    type: string
    minLength: 1
    description: >-
      with `inputs: folders`: the folder of target folders (`<name>/neutral.<ext>`,
      `<name>/landmarks.json`, optional `<name>/reference/<capture>/<frame>.<ext>`)
  results_dir: {type: string, minLength: 1, default: results, description: "results go to `<results_dir>/<capture>/<target>/`"}
  ict_facekit_dir:
    type: string
    minLength: 1
    description: "with `inputs: ict_capture`, `ict_evaluation` or `ict_photos`: the ICT FaceKit folder (holding `FaceXModel/`)"
  ict_capture_frames:
    type: integer
    minimum: 2
    maximum: 100000
    default: 300
    description: "with `inputs: ict_capture`: frames of the built performance"
  london_set_dir:
    type: string
    minLength: 1
    description: "with `inputs: london_evaluation`: the Face Research Lab London Set folder (holding `neutral_front/`)"
  london_people:
    type: array
    minItems: 1
    maxItems: 102
    uniqueItems: true
    items: {type: string, pattern: "^[0-9]{3}$"}
    default: ["001", "002", "004", "006", "009", "012"]
    description: >-
      with `inputs: london_evaluation`: the people, each a capture `london_<id>`
      (neutral, smile) and a target `<id>` with their own smile as its reference
  pairs:
    description: '`all`: every capture onto every target of its kind; or a list of `{capture: NAME, target: NAME}`'
    default: all
    oneOf:
      - {const: all}
      - type: array
        minItems: 1
        items:
          type: object
          additionalProperties: false
          required: [capture, target]
          properties:
            capture: {type: string, minLength: 1}
            target: {type: string, minLength: 1}
  fps:
    type: number
    exclusiveMinimum: 0
    maximum: 1000
    default: 30
    description: "frames per second of the capture: USD `timeCodesPerSecond` and `framesPerSecond`"
  meters_per_unit:
    type: number
    exclusiveMinimum: 0
    maximum: 1000
    default: 0.01
    description: "the inputs' unit in metres (0.01: centimetres), USD `metersPerUnit`"
  up_axis: {enum: [Y, Z], default: Y, description: "USD `upAxis`, the inputs' up direction"}
  frames_per_job:
    type: integer
    minimum: 1
    maximum: 10000
    default: 25
    description: "frames solved by one job; each job starts Python once and factors the VTC system once. Longer captures run faster in larger jobs, and an edited frame reruns its job's frames: `config/ict.yaml` (300 frames) takes 50 (figures: docs/benchmarks.md, bench_workflow)"
  mesh_image_width:
    type: integer
    minimum: 64
    maximum: 16384
    default: 2048
    description: "pixels across the mesh image (the height follows the face's aspect)"
  sampler:
    enum: [mesh_image, exact]
    default: mesh_image
    description: "`mesh_image` (the paper's lookup in the rendered mesh image) or `exact` (ray casting on the target mesh)"
  correspondence:
    enum: [paper, refined]
    default: paper
    description: >-
      `paper`: the paper's correspondence (cylinder, mesh image, feature-point triangulation, topology
      correction); `refined`: then densely refined by non-rigid ICP so that every source vertex is
      matched and none slides (`stages/refine.py`; figures in docs/method.md)
  output_topology:
    enum: [target, source]
    default: target
    description: >-
      `target`: frames on the target's own mesh, vertex order and UVs;
      `source`: on the source mesh reduced by topology correction
  method:
    description: >-
      one method or a list: `vtc` (the paper's) or a baseline:
      `deformation_transfer` (Sumner & Popović 2004) or `expression_cloning`
      (Noh & Neumann 2001) for meshes, `eri` (expression ratio images, Liu et
      al. 2001) for photos. A pair runs the listed methods of its kind, `vtc` at
      the top of the pair's folder and each baseline in `<method>/`; a kind
      present that none fits is a configuration error
    default: vtc
    oneOf:
      - &method {enum: [vtc, eri, deformation_transfer, expression_cloning]}
      - {type: array, minItems: 1, maxItems: 4, uniqueItems: true, items: *method}
  shape_names:
    type: object
    additionalProperties: {type: string, minLength: 1}
    default: {}
    description: >-
      a capture's shapes (`shapes/<name>.<ext>`) keep their file stems as names in the rig
      (`rig.usdc`); this maps a stem to another name there, e.g. `{jaw_open: jawOpen}`
  rig_usda:
    type: boolean
    default: false
    description: "`true`: also `rig.usda`, the rig as text, beside `rig.usdc`"
  metrics:
    type: boolean
    default: true
    description: "the quality figures of every result (`metrics.json`, `metrics.csv`) and `<results_dir>/evaluation.{csv,md,html}`"
  pictures:
    type: boolean
    default: true
    description: "shaded views (`pictures/`), error heat maps where a reference is given, and side-by-side sheets (`sheets/`) of the pictured frames; in 2D the warped pictures of `intermediates/`"
  preview:
    type: boolean
    default: false
    description: "`true`: also `preview.mp4` per 3D pair and method, the whole sequence's front views at `fps`"
  picture_frames:
    description: '`auto` (a quarter, half and three quarters into each capture) or a list of frame names (those a capture lacks are skipped)'
    default: auto
    oneOf:
      - {const: auto}
      - {type: array, minItems: 1, maxItems: 100, items: {type: string, minLength: 1}}
