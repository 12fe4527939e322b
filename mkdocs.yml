site_name: Hermite Heart
site_description: Cubic-Hermite cardiac meshes shaped in Blender, simulated by a REST solver service
docs_dir: docs
site_dir: site
strict: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_if_no_docstring: false
            members_order: source
            heading_level: 2

# Every page must be in the nav (validation.nav.omitted_files: warn, and the build is strict).
nav:
  - Home: index.md
  - How data flows: overview.md
  - Tutorials:
      - Blender: tutorials/blender.md
      - Headless (command line): tutorials/headless.md
      - REST service: tutorials/rest.md
      - Reproducing the paper: tutorials/reproduction.md
      - "Headless beats: progress, Ctrl-C, partial results": headless.md
      - "Reading a beat: regional strain, bull's-eyes, renders": regional.md
      - "The pericardium and the base: epicardial and valve-plane springs": pericardium.md
      - "The closed valves' lid: the cavity pressure on the orifice": lid-load.md
      - Anatomical templates fitted to a human heart: anatomy.md
      - "The human four-chamber heart through the reproduction": human-four-chamber.md
      - "The paper's validation metrics, calibration, envelope": reproduction-metrics.md
  - Reference:
      - Templates: reference/templates.md
      - Physiology defaults and the beat-request builder: physiology-defaults.md
      - The heart-mesh document: reference/heart-mesh.md
      - Importing EX meshes: reference/ex-import.md
      - The simulation request: reference/simulation-request.md
      - Command line: reference/cli.md
      - Service limits and refusals: reference/service-api.md
      - "Service hardening: storage faults, shared jobs, bounds": service-hardening.md
      - "The beat protocol in pieces: state, checkpoints, failures": beat-protocol.md
      - Unloading: reference/unloading.md
      - Performance settings: reference/performance.md
      - "The coupled 3D-0D step: one bordered Newton, strategy objects": reference/coupled-step.md
      - "Both cores; the kernels and Newton splits (issues 21, 27)": threads.md
      - Verification figures: reference/verification.md
      - Development and tests: development.md
      - "Module map: the split modules (issue 27)": reference/module-map.md
  - API (from docstrings):
      - shared: api/shared.md
      - solver_service: api/solver_service.md
  - Records:
      - Heartbeat on the human LV: records/heartbeat-lv.md
      - Solver performance: records/solver-performance.md
      - "Beat speed: the profile, old vs new, Land P1-P3": performance.md
      - Jafari 2019 on the defaults: records/jafari2019.md
      - Reproduction record: records/reproduction-record.md
      - Mutation pass over the beat core: records/mutation-pass.md
