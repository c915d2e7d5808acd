# The docs: `make docs` builds them into site/ with --strict (offline: no plugin fetches
# anything). The command pages are generated from team.cli's argparse parsers by
# docs/hooks.py at build time, so they cannot drift from the code; the API pages come from
# the docstrings (mkdocstrings, read statically by griffe: nothing is imported).
site_name: robot-team
site_description: A team of simulated robots building and sharing Growing Neural Gas visual memories
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks.py
  make_results.py
hooks:
  - docs/hooks.py
theme:
  name: material
  font: false            # no fonts fetched from a CDN: the pages work offline
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:       # --8<-- "examples/notebook.py": the docs show the script the tests run
      base_path: [.]
      check_paths: true
  - pymdownx.highlight
validation:
  links:
    anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Python API:
      - The notebook path: python.md
      - Reference: api.md
  - Commands:
      - Using the commands: manual.md
      - Every command and option: commands.md
  - File formats: formats.md
  - The campus and N areas: campus.md
  - Links between robots: links.md
  - Memory models and features: memories.md
  - "The memories study: a full run": memories-study.md
  - Robots over zenoh: zenoh.md
  - Sweeps on dask: dask.md
  - Your own footage: footage.md
  - Foxglove and ROS 2: foxglove-and-ros2.md
  - Performance: performance.md
  - Measured on this machine: measurements.md
  - Results: results.md
  - Development: development.md
  - Changelog: changelog.md
