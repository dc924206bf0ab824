site_name: amp_dsl — Manipulation Primitive Nets
docs_dir: docs
site_dir: site
strict: true
nav:
  - Home: index.md
  - Tutorials:
      - A first guarded insertion: tutorials/first-insertion.md
      - A first learned primitive: tutorials/first-learned.md
      - A first skill from a demonstration: tutorials/first-demonstration.md
  - Reference:
      - Language reference: reference.md
      - The language by example: language.md
      - Frames and the TCP: frames.md
      - Diagnostics: diagnostics.md
      - Tools: tools.md
  - Worlds: worlds.md
  - Runtime: runtime.md
  - Learning: learning.md
  - Scale-out on Ray: scale-out.md
  - Results: results.md
  - Architecture: architecture.md
markdown_extensions:
  - toc:
      permalink: true
  - attr_list
  - tables
  - fenced_code
  - codehilite:
      guess_lang: false
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
