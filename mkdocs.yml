# The documentation site: `make docs` builds it into build/site with `mkdocs build --strict`
# (every warning is an error). The pages are docs/**/*.md; their Python blocks and their
# console examples run as tests (tests/test_docs.py).
site_name: hemofmu
site_description: The circulation with coronary block and POLVAD assist device as one CasADi DAE, compiled to a real FMI 2.0 FMU
docs_dir: docs
site_dir: build/site
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_submodules: true
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]

nav:
  - Home: index.md
  - User guide:
      - Scenarios and models as data: guide/scenarios.md
      - The FMU and FMI masters: guide/fmu.md
      - Coupled systems as SSP packages: guide/ssp.md
      - Studies: guide/studies.md
      - Driver-side sensors and bench plants: guide/driver-sensors.md
      - The vad-bench (estimator scored over a design): guide/vad-bench.md
      - Sensor faults, fallback and alarm: guide/sensor-faults.md
      - POLVAD identification and control: guide/polvad.md
      - Hybrid mode in real time: guide/realtime.md
      - The model in a browser: guide/web.md
  - Numerics:
      - The co-simulation solver: numerics/solver.md
      - Error control: numerics/error-control.md
      - Events and failures: numerics/events.md
      - Periodic steady state: numerics/steady-state.md
      - What each figure costs: numerics/cost.md
  - Readings of the paper: paper.md
  - Measured figures: measured.md
  - Architecture:
      - Stages and imports: architecture/index.md
      - Add a component: architecture/add-component.md
      - Add an index: architecture/add-index.md
      - Add a study: architecture/add-study.md
  - API reference:
      - reference/index.md
      - components: reference/components.md
      - model: reference/model.md
      - solve: reference/solve.md
      - codegen: reference/codegen.md
      - output: reference/output.md
      - fmu: reference/fmu.md
      - run: reference/run.md
      - realtime: reference/realtime.md
      - web: reference/web.md
      - studies: reference/studies.md
      - vad: reference/vad.md
      - demo: reference/demo.md
      - cli: reference/cli.md
