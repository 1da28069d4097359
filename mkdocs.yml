# `make docs` builds this site offline into site/ (mkdocs build --strict: any warning fails).
site_name: synergy-toolkit
site_description: Task-space synergies for upper-limb prostheses
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  roles.py
extra:
  generator: false  # no "Made with Material" link
theme:
  name: material
  font: false  # no Google fonts: the build and the pages fetch nothing
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]  # the sources of this checkout, read statically (griffe), not the installed copy
          options:
            extensions: [docs/roles.py:RolesToMarkdown]  # reST roles as links
            docstring_style: sphinx
            show_submodules: true
            show_root_heading: false  # the page title names the package
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            show_if_no_docstring: true  # every public name, documented or not
            heading_level: 2
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
nav:
  - Home: index.md
  - Conventions: conventions.md
  - The arm: arm.md
  - The synergies: method.md
  - Recordings: recordings.md
  - Online (LSL): online.md
  - Analysis: analysis.md
  - Simulation: simulation.md
  - Fidelity: fidelity.md
  - Previews and verify: viz.md
  - Command line: cli.md
  - Performance: performance.md
  - API:
      - toolkit: api/toolkit.md
      - toolkit.runtime: api/runtime.md
      - toolkit.io: api/io.md
      - toolkit.arm: api/arm.md
      - toolkit.synergy: api/synergy.md
      - toolkit.recordings: api/recordings.md
      - toolkit.streams: api/streams.md
      - toolkit.analysis: api/analysis.md
      - toolkit.viz: api/viz.md
      - toolkit.report: api/report.md
      - planners: api/planners.md
      - toolkit.cli: api/cli.md
validation:  # with --strict, each of these fails the build
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
