# The docs site: `make docs` (mkdocs build --strict into site/). The pages are docs/*.md as they are,
# the home page is README.md, the API reference comes from the docstrings (docs/api.md), and the
# tutorial page is docs/tutorial.py (docs/hooks.py renders both); the docstrings' Sphinx roles become links
# (docs/griffe_roles.py).
site_name: formation
site_description: Leader-follower formation control of unicycle robots with inter-robot collision avoidance
docs_dir: docs
site_dir: site
use_directory_urls: false
strict: true
# Headings get GitHub's anchors (the docs' links are written for GitHub), and a link to a missing anchor
# fails the strict build.
validation:
  anchors: warn
exclude_docs: |
  hooks.py
  griffe_roles.py
  tutorial.ipynb
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks.py
markdown_extensions:
  - tables
  - toc:
      permalink: true
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
  - admonition
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions: [docs/griffe_roles.py:SphinxRoles]
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_if_no_docstring: false
            members_order: source
            filters: public
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            heading_level: 2
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Using it:
      - Scenarios: scenarios.md
      - Sweeps: sweeps.md
      - Outputs: outputs.md
      - Errors: errors.md
      - Viewer: viewer.md
      - ROS 2 bags: ros2.md
      - Learning environments: envs.md
  - The methods:
      - Control: control.md
      - Supervisors: supervisors.md
      - Formations: formations.md
      - Safety filters: safety.md
      - Reproduction of the paper: reproduction.md
      - Evaluation: evaluation.md
      - Performance: performance.md
      - References: references.md
  - Architecture: architecture.md
  - API reference: api.md
