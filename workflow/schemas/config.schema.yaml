$schema: "https://json-schema.org/draft/2020-12/schema"
description: Configuration of the expression-analogy workflow (documented in config/README.md)
type: object
additionalProperties: false
properties:
  captures_dir: {type: string, minLength: 1, description: folder of capture folders}
  targets_dir: {type: string, minLength: 1, description: folder of target folders}
  results_dir: {type: string, minLength: 1, description: where results are written}
  demo: {type: boolean, default: false, description: write the synthetic demo inputs first}
  ict_capture:
    description: build the capture and targets from the ICT FaceKit model first
    type: object
    additionalProperties: false
    required: [dir]
    properties:
      dir: {type: string, minLength: 1, description: the ICT FaceKit folder (holding FaceXModel/)}
      frames: {type: integer, minimum: 2, maximum: 100000, default: 300}
  pairs:
    description: '"all" or a list of {capture, target}'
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
  fps: {type: number, exclusiveMinimum: 0, maximum: 1000, default: 30}
  meters_per_unit: {type: number, exclusiveMinimum: 0, maximum: 1000, default: 0.01}
  up_axis: {enum: [Y, Z], default: Y}
  frames_per_job: {type: integer, minimum: 1, maximum: 10000, default: 25}
  mesh_image_width: {type: integer, minimum: 64, maximum: 16384, default: 2048}
  sampler: {enum: [mesh_image, exact], default: mesh_image}
  output_topology: {enum: [target, source], default: target}
  method:
    description: "one method or a list: vtc (the paper's); baselines: 3D deformation_transfer, expression_cloning; 2D eri"
    default: vtc
    oneOf:
      - &method {enum: [vtc, eri, deformation_transfer, expression_cloning]}
      - {type: array, minItems: 1, maxItems: 4, uniqueItems: true, items: *method}
  metrics: {type: boolean, default: true, description: "figures of every result (stages/metrics.py) and the evaluation table"}
  pictures: {type: boolean, default: true, description: "views, heat maps and side-by-side sheets of the pictured frames"}
  preview: {type: boolean, default: false, description: "an MP4 of every 3D result sequence (front view)"}
  picture_frames:
    description: '"auto" (a quarter, half and three quarters into each capture) or a list of frame names'
    default: auto
    oneOf:
      - {const: auto}
      - {type: array, minItems: 1, maxItems: 100, items: {type: string, minLength: 1}}
  london_evaluation:
    description: build the 2D evaluation set (captures, targets, references) from the London Set photos first
    type: object
    additionalProperties: false
    required: [dir, people]
    properties:
      dir: {type: string, minLength: 1, description: the Face Research Lab London Set folder}
      people: {type: array, minItems: 1, maxItems: 102, uniqueItems: true, items: {type: string, pattern: "^[0-9]{3}$"}}
  ict_evaluation:
    description: build the evaluation set (captures, targets, references) from the ICT FaceKit model first
    type: object
    additionalProperties: false
    required: [dir]
    properties:
      dir: {type: string, minLength: 1, description: the ICT FaceKit folder (holding FaceXModel/)}
required: [captures_dir, targets_dir, results_dir]
