site_name: rlseg
site_description: Semantic segmentation of indoor RGB-D images by per-category binary segmenters and a learned policy
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/cli_reference.py
nav:
  - Home: index.md
  - User guide:
      - Install: install.md
      - Segment your camera's frames: segment.md
      - The Python API: api.md
      - Label subsets and scenes: labels-and-scenes.md
      - Teach rlseg a new object: new-category.md
      - Policies: policies.md
      - Writing plugins: plugins.md
      - Model files, packs and trust: models-and-trust.md
      - Datasets: datasets.md
      - Running on a Dask cluster: cluster.md
      - Commands in short: commands.md
  - The science:
      - Reproducing the paper: reproduce.md
      - The method: method.md
      - Measured choices: measured_choices.md
      - Speed: speed.md
      - Results:
          - The paper's experiments: results/report.md
          - Per-class Jaccard: results/jaccard.md
          - 40 classes: results/forty_classes.md
      - Binary Jaccard: binary_jaccard.md
      - Inference cost: inference_cost.md
  - Reference:
      - Python API: reference/api.md
      - Command line: reference/cli.md
      - How the code is laid out: architecture.md
  - Changelog: changelog.md
  - Contributing: contributing.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            docstring_options:
              # a plugin's parameters are keyword arguments checked against its table
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            members_order: source
validation:
  links:
    # links to files of the repository outside docs/ (benchmarks, sources) are checked by
    # tests/test_docs.py instead
    not_found: info
    unrecognized_links: info
