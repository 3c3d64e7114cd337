site_name: EXT_scml
site_description: Single-camera, multi-light imaging (RTI and photometric stereo) in glTF 2.0
# Where the site is served; set SCML_SITE_URL when it lives under a sub-path (the 404 page's links follow it).
site_url: !ENV [SCML_SITE_URL, "http://localhost:8000/"]
docs_dir: docs
site_dir: build/site
strict: true
use_directory_urls: false
theme:
  name: mkdocs
  # Code is highlighted at build time by Pygments (pymdownx.highlight): no script from a CDN.
  highlightjs: false
  navigation_depth: 3
# Serves KaTeX (from the npm package) and the Pygments stylesheet from the site itself.
hooks:
  - tools/docs_hooks.py
  - tools/mkdocs_viewer.py
  - tools/docs_tables.py
extra_css:
  - assets/site.css
  - assets/pygments.css
  - assets/katex/katex.min.css
extra_javascript:
  - assets/katex/katex.min.js
  - assets/katex/contrib/auto-render.min.js
  - assets/math.js
nav:
  - Home: index.md
  - Guides:
      - Getting started: getting-started.md
      - Converting legacy files: legacy-formats.md
      - Converting a collection: collections.md
      - Viewing files: viewing.md
      - Large captures (pyramids): large-captures.md
  - Specification:
      - The specification: spec/EXT_scml/README.md
      - Examples: examples.md
      - Requirement index: requirements.md
      - Validator issue codes: validator-issues.md
  - Evidence:
      - Choosing a method: choosing-a-method.md
      - Performance: performance.md
  - Schema reference:
      - reference/index.md
      - Root (glTF.EXT_scml): reference/glTF.EXT_scml.md
      - Material (material.EXT_scml): reference/material.EXT_scml.md
      - View: reference/view.md
      - Tile: reference/tile.md
      - Pyramid: reference/pyramid.md
      - Pyramid image: reference/pyramidImage.md
      - Band: reference/band.md
      - Model: reference/model.md
      - PTM model: reference/model.ptm.md
      - HSH model: reference/model.hsh.md
      - PCA-RBF model: reference/model.rbf.md
      - Bilinear PCA model: reference/model.bilinear.md
      - Lambertian model: reference/model.lambertian.md
      - Coefficient plane: reference/plane.md
      - Map: reference/map.md
      - Acquisition: reference/acquisition.md
      - Light: reference/light.md
      - Source file: reference/source.md
      - Processing step: reference/processingStep.md
      - Annotations: reference/annotations.md
      - Annotation: reference/annotation.md
      - Annotation layer: reference/annotationLayer.md
      - Viewer settings: reference/viewerSettings.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight:
      use_pygments: true
  - pymdownx.superfences
  # $...$ and $$...$$ as GitHub renders them; KaTeX typesets them in the browser (assets/math.js).
  - pymdownx.arithmatex:
      generic: true
