# The documentation site: `mkdocs build --strict` (tests/test_docs_site.py builds it on every run
# of the test suite). The example certificate pages come from reports/examples (docs/hooks.py).
site_name: pac-certify
site_description: PAC-Bayes generalization certificates for robot policies
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
nav:
  - Home: index.md
  - Tutorials:
      - Certify your own trained policies: tutorials/own-policies.md
      - Write a simulator plugin: tutorials/simulator-plugin.md
  - Reference:
      - The bounds: reference/bounds.md
      - Inputs and outputs: reference/inputs.md
  - Example certificate: example/certificate.md
hooks:
  - docs/hooks.py
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
