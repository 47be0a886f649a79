site_name: semgrasp-env
site_description: Does a generated human grasp hold? Gymnasium lift environments on MuJoCo.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/api_tree.py
theme:
  name: material
  font: false  # no web fonts: the site works offline
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [build/api-src]
          options:
            docstring_style: google
            # Parameters without annotations (gym kwargs, duck-typed envs) are documented
            # in words; griffe would warn for each.
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
validation:
  links:
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
nav:
  - Home: index.md
  - Installation: install.md
  - User guide:
      - Command line: cli.md
      - Grasp files and the MANO-like hand: grasp-files.md
      - Lift environments: environments.md
      - Physics settings: physics.md
      - Objects: objects.md
      - Reference grasps: synthesis.md
      - Shadow hand and retargeting: shadow.md
      - Training and policies: policies.md
      - Scoring grasps: scoring.md
      - Scoring on a cluster (Ray): cluster.md
  - Format specification: format.md
  - Benchmarks and figures: benchmarks.md
  - API reference: api/index.md
