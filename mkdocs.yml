site_name: more-data
site_description: Multi-view 3D datasets and models for MORE, as a DVC pipeline
docs_dir: docs
site_dir: site
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Conventions: conventions.md
  - The DVC pipeline: pipeline.md
  - Command line: cli.md
  - Views, pose and evaluation: selection.md
  - Shards and their consumers: shards.md
  - Other multi-view methods: consumers.md
  - Results: results.md
  - History: history.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Scenes: scenes.md
  - Scale-out: scale-out.md
  - Design notes: design.md
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
