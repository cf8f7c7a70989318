site_name: mjnav
site_description: Decentralized safe navigation of many differential-drive robots (MA-CLF-QP) simulated in MuJoCo
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy, search.highlight]
  palette: {primary: blue grey}
hooks: [docs/hooks.py]
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options: {show_source: false, docstring_style: google, show_root_heading: true, members_order: source,
                    show_if_no_docstring: false, heading_level: 2}
markdown_extensions:
  - admonition
  - tables
  - toc: {permalink: true}
  - pymdownx.superfences
  - pymdownx.snippets: {base_path: [".", "docs"], check_paths: true}
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Scenario files: scenarios.md
  - The controller: controller.md
  - Sweeps and comparisons: sweeps.md
  - Learning environments: env.md
  - Recordings and replay: recordings.md
  - Extending: extending.md
  - Physics fidelity: fidelity.md
  - Metrics: metrics.md
  - Performance: performance.md
  - Python API: api.md
  - Development: development.md
  - Changelog: changelog.md
exclude_docs: |
  hooks.py
