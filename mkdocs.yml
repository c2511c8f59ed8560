# The documentation site (make docs): MkDocs over docs/, the API reference by mkdocstrings from
# the docstrings.  --strict turns every warning into an error: a link to a page that does not
# exist, an anchor that no heading makes (validation below), an object the reference cannot find.
site_name: qrm-toolchain
site_description: Derived, machine-checked, generated and fast dynamics and control of a quadrotor with a serial arm
site_url: https://qrm-toolchain.readthedocs.io/
docs_dir: docs
site_dir: build/site
strict: true
hooks:
  - docs/hooks/package_tree.py
exclude_docs: |
  hooks/

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
    - search.highlight

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - tables
  - attr_list
  - toc:
      permalink: true
      # GitHub's heading anchors (a heading's words, lowercased, spaces to '-', '--' kept), so
      # a link works the same on the site and in the repository's Markdown viewer.
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [build/docs-src]
          options:
            extensions:
              - docs/hooks/plain_docstrings.py:PlainDocstrings
            docstring_style: numpy
            show_root_heading: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Using it:
      - The model file: model-file.md
      - Missions: missions.md
      - Sweeps: sweeps.md
      - Sweeps at the speed of the batch: sweep-speed.md
      - Derivatives of the dynamics: derivatives.md
      - The C controller: c-controller.md
      - MuJoCo (MJCF): mjcf.md
      - Animations and figures: visualization.md
  - The paper:
      - Conventions: conventions.md
      - Errata: paper-errata.md
      - The controller: controller.md
      - Reproducing §IV: reproduction.md
      - Robustness: robustness.md
      - Linearization and LQR: lqr.md
      - Trajectory optimization: planning.md
      - Predictive control (NMPC): nmpc.md
      - The NMPC's Crocoddyl anchor: nmpc-anchor.md
      - Verification: verification.md
  - Benchmarks: benchmarks.md
  - Architecture: architecture.md
  - API reference:
      - Overview: api/index.md
      - load_model and simulate: api/runtime.md
      - The model object: api/model.md
      - Missions, results, plant options: api/simulation.md
      - Sweeps: api/sweep.md
      - Model files (formats): api/formats.md
      - The derivation (derive): api/derive.md
  - Changelog: changelog.md
