site_name: clgp-casadi
site_description: Concurrent-learning + Gaussian-process feedback-linearization tracking control, built on CasADi
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
plugins:
  - search
  - gen-files:
      scripts:
        - docs/gen_cli_reference.py
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: false
nav:
  - Home: index.md
  - Theory: theory.md
  - Tutorials:
      - Define a plant: tutorials/define-a-plant.md
      - "From the ideal loop to a real one": tutorials/real-loop.md
      - "The controller in your own loop": tutorials/user-loop.md
      - "Plants with several inputs (robot arms, vessels)": tutorials/multi-input.md
      - Reproduce the paper: reproduction.md
      - Generate and embed C: codegen.md
      - "Make, CMake and a bare-metal target": deploy.md
      - "The controller as an FMU (Simulink, OpenModelica)": tutorials/fmu.md
      - Verify a design: verification.md
      - Run a campaign on Dask: tutorials/campaign-on-dask.md
      - From pip install to C in ten minutes: tutorials/newcomer.md
      - "Margins and interconnection with python-control": tutorials/python-control.md
  - Reference:
      - Python API: reference/api.md
      - Command line: reference/cli.md
      - Plant files: reference/plant-file.md
      - JSON formats: reference/json.md
  - Performance: performance.md
  - Develop: develop.md
