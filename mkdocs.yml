site_name: dualarm
site_description: Collision-free motion planning (the RNN/QP planner of the paper on RNN-based collision-free motion planning for dual manipulators) and safe RL on dual-arm robots
repo_url: https://github.com/dualarm/dualarm
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - User guide:
      - Environments: environments.md
      - Robot models: robot-models.md
      - Bring your own robot: robots.md
      - Planners: planners.md
      - The safety shield: shield.md
      - Training: training.md
  - Results:
      - Reproducing the paper: paper.md
      - Benchmark: benchmark.md
      - "Benchmark: every metric": results/agents.md
      - "Tuning: every trial": results/tuning/README.md
      - "Tracks: where the planner is not the optimum": tracks.md
      - Performance: performance.md
      - Known limitations: limitations.md
  - API reference:
      - dualarm_env: api/dualarm_env.md
      - planners: api/planners.md
      - train: api/train.md
      - evaluate: api/evaluate.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn
