site_name: obscurance
site_description: Obscurance (ambient-occlusion-like) relief shading of DEMs, after A. V. Smal's illumination model for landscapes
docs_dir: docs
strict: true
exclude_docs: |
  *.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    - scheme: default
      toggle: {icon: material/weather-night, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/weather-sunny, name: Light mode}
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - mkdocs-click
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Methods:
      - The methods: methods.md
      - The default method: method-default.md
      - The horizon integral: method-horizon.md
      - Sky light: sky.md
  - Commands:
      - Using the commands: commands.md
      - Command reference: cli.md
      - Options: options.md
      - Batch: batch.md
  - QGIS: qgis.md
  - Units and conventions: units.md
  - Calibration: calibration.md
  - Performance: performance.md
  - Python API: api.md
  - Development:
      - Development: development.md
      - Architecture: architecture.md
      - Testing: testing.md
  - Changelog: changelog.md
