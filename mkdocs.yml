# Documentation site: `mkdocs build --strict` (run by .ci/run). Builds offline:
# no web fonts (theme.font: false), no CDN script; equations are LaTeX in the
# pages, turned into MathML at build time by docs/_hooks/mathml.py (latex2mathml).
site_name: stsmc_pin
site_description: BF-STA-TSMC trajectory tracking for any URDF arm, on Pinocchio
strict: true
# The griffe extension and the hooks are build code, not pages.
exclude_docs: |
  _griffe/
  _hooks/

hooks:
  - docs/_hooks/mathml.py

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - content.code.copy
  palette:
    scheme: default

nav:
  - Home and quickstart: index.md
  - Theory: theory.md
  - Results: results.md
  - Performance: performance.md
  - Robustness: robustness.md
  - Using the controller on your robot: robot-loop.md
  - Command line: cli.md
  - Configuration files: configuration.md
  - Adding a kind (plugins): extending.md
  - Security and failure behaviour: security.md
  - Tutorials:
      - Your own URDF: tutorials/own-urdf.md
      - Bringing your own robot: tutorials/own-robot.md
      - Tuning the gains: tutorials/tuning.md
      - Model uncertainty and disturbances: tutorials/uncertainty.md
      - Replay in the browser: tutorials/replay.md
      - Reading the metrics: tutorials/metrics.md
      - Monte Carlo on a cluster: tutorials/monte-carlo-cluster.md
      - Cartesian paths: tutorials/cartesian.md
  - Developers:
      - Testing the law from outside: developers/testing.md
      - "The compiled law: records and kinds": developers/kernel.md
      - The mutation run: developers/mutation.md
  - API reference:
      - Overview: api/index.md
      - stsmc_pin.robot: api/robot.md
      - stsmc_pin.models: api/models.md
      - stsmc_pin.meshes: api/meshes.md
      - stsmc_pin.two_link: api/two_link.md
      - stsmc_pin.control: api/control.md
      - stsmc_pin.reference: api/reference.md
      - stsmc_pin.cartesian: api/cartesian.md
      - stsmc_pin.task_space: api/task_space.md
      - stsmc_pin.disturbance: api/disturbance.md
      - stsmc_pin.plant: api/plant.md
      - stsmc_pin.simulate: api/simulate.md
      - stsmc_pin.integrators: api/integrators.md
      - stsmc_pin.mujoco_plant: api/mujoco_plant.md
      - stsmc_pin.faults: api/faults.md
      - stsmc_pin.result: api/result.md
      - stsmc_pin.run_file: api/run_file.md
      - stsmc_pin.outputs: api/outputs.md
      - stsmc_pin.metrics: api/metrics.md
      - stsmc_pin.figures: api/figures.md
      - stsmc_pin.png: api/png.md
      - stsmc_pin.replay: api/replay.md
      - stsmc_pin.visual: api/visual.md
      - stsmc_pin.robustness: api/robustness.md
      - stsmc_pin.sweep: api/sweep.md
      - stsmc_pin.tune: api/tune.md
      - stsmc_pin.config: api/config.md
      - stsmc_pin.registry: api/registry.md
      - stsmc_pin.fields: api/fields.md
      - stsmc_pin.cli: api/cli.md
      - stsmc_pin.errors: api/errors.md
      - stsmc_pin.interrupts: api/interrupts.md
  - Changelog: changelog.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/_griffe/sphinx_roles.py
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true

# Broken links and anchors fail the strict build.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
