# The documentation site: `mkdocs serve`, or `mkdocs build --strict` (tests/test_docs.py builds it).
site_name: spong_mj
site_description: Spong's Acrobot swing-up (IEEE CSM 1995) on MuJoCo and MJX
docs_dir: docs
exclude_docs: |
  /hooks/

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
    - toc.follow

nav:
  - Overview: index.md
  - Guide:
      - Model: model.md
      - Controllers: controllers.md
      - One closed loop: simulate.md
      - Figures: figures.md
      - Gain maps: maps.md
      - Exploring a map: explore.md
      - Studies: studies.md
      - Scores: scores.md
      - Tuning: tuning.md
  - Inside:
      - Engines: engines.md
      - Benchmarks: benchmarks.md
      - Architecture: architecture.md
  - API reference: api.md
  - Changelog: changelog.md

hooks:
  - docs/hooks/images.py

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            # the package serves its public names on first use (__getattr__): inspect it, and document
            # each name of __all__ as the package serves it (docs/hooks/public_api.py)
            force_inspection: true
            extensions:
              - docs/hooks/public_api.py:PublicNames
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: alphabetical
            filters: ["!^_"]
            summary:
              attributes: true
              functions: true
              classes: true
              modules: false
            show_signature: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_source: false
            show_bases: true
            show_attribute_values: false  # the built-in laws' values are reprs of functions
            docstring_section_style: list
