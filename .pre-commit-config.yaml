# Git hooks: `pip install -e ".[dev]"` (or `.venv/bin/pip install pre-commit`), then `pre-commit install`.
# Every hook is local and installs from PyPI (no hook repository is cloned), with ruff pinned as in
# pyproject.toml's test extra, so a hook and `bash scripts/test.sh` give the same verdict.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --force-exclude
        language: python
        additional_dependencies: ["ruff==0.17.7"]
        types_or: [python, pyi]
      # ruff format: a check that the code passes, not a wholesale reformat. The code base predates it and
      # keeps its own layout (aligned continuation lines, which ruff format would rewrite in 257 of
      # its files), so those files are excluded below (the list of 2026-12-22); new files are formatted, and a file
      # leaves the list in a commit of its own that only formats it.
      - id: ruff-format
        name: ruff format
        entry: ruff format --force-exclude
        language: python
        additional_dependencies: ["ruff==0.17.7"]
        types_or: [python, pyi]
        exclude: |
          (?x)^(
            benchmarks/bench_coils\.py|
            benchmarks/bench_engines\.py|
            benchmarks/bench_ground\.py|
            benchmarks/bench_inflight\.py|
            benchmarks/bench_io\.py|
            benchmarks/bench_natural\.py|
            benchmarks/bench_observatory\.py|
            benchmarks/bench_observatory_adjusted\.py|
            benchmarks/bench_offsets\.py|
            benchmarks/bench_pipeline\.py|
            benchmarks/bench_spin\.py|
            benchmarks/io_floor\.py|
            benchmarks/pipeline_memory\.py|
            benchmarks/run\.py|
            benchmarks/spin_coverage\.py|
            examples/calibrate_in_memory\.py|
            examples/natural_real_data\.py|
            scripts/errors_table\.py|
            setup\.py|
            src/fluxcal/__init__\.py|
            src/fluxcal/_thresholds\.py|
            src/fluxcal/calibration/caljson\.py|
            src/fluxcal/calibration/documents/__init__\.py|
            src/fluxcal/calibration/documents/_common\.py|
            src/fluxcal/calibration/documents/alignment\.py|
            src/fluxcal/calibration/documents/ground\.py|
            src/fluxcal/calibration/documents/offsets\.py|
            src/fluxcal/calibration/documents/scalar\.py|
            src/fluxcal/calibration/imap\.py|
            src/fluxcal/calibration/imap_igep\.py|
            src/fluxcal/calibration/imap_l2\.py|
            src/fluxcal/calibration/model\.py|
            src/fluxcal/calibration/selene\.py|
            src/fluxcal/calibration/spin\.py|
            src/fluxcal/calibration/view\.py|
            src/fluxcal/capability\.py|
            src/fluxcal/cli/_describe\.py|
            src/fluxcal/cli/_observatory_adjusted\.py|
            src/fluxcal/cli/_progress\.py|
            src/fluxcal/cli/_safety\.py|
            src/fluxcal/cli/_store_show\.py|
            src/fluxcal/cli/_summary\.py|
            src/fluxcal/cli/_util\.py|
            src/fluxcal/cli/calibration\.py|
            src/fluxcal/cli/coil\.py|
            src/fluxcal/cli/demo\.py|
            src/fluxcal/cli/ground\.py|
            src/fluxcal/cli/inflight\.py|
            src/fluxcal/cli/info\.py|
            src/fluxcal/cli/main\.py|
            src/fluxcal/cli/natural\.py|
            src/fluxcal/cli/observatory\.py|
            src/fluxcal/cli/offset\.py|
            src/fluxcal/cli/pipeline\.py|
            src/fluxcal/cli/spin\.py|
            src/fluxcal/coils/_fast\.py|
            src/fluxcal/coils/fit\.py|
            src/fluxcal/coils/loops\.py|
            src/fluxcal/coils/model\.py|
            src/fluxcal/coils/sh\.py|
            src/fluxcal/coils/turntable\.py|
            src/fluxcal/demo\.py|
            src/fluxcal/errors\.py|
            src/fluxcal/experiments/coils\.py|
            src/fluxcal/experiments/inflight\.py|
            src/fluxcal/experiments/linearity\.py|
            src/fluxcal/experiments/natural\.py|
            src/fluxcal/experiments/offsets\.py|
            src/fluxcal/experiments/provenance\.py|
            src/fluxcal/experiments/requirements\.py|
            src/fluxcal/experiments/results\.py|
            src/fluxcal/experiments/telemetry\.py|
            src/fluxcal/geometry\.py|
            src/fluxcal/ground/campaign\.py|
            src/fluxcal/ground/fit\.py|
            src/fluxcal/ground/identifiability\.py|
            src/fluxcal/ground/linearity\.py|
            src/fluxcal/ground/model\.py|
            src/fluxcal/ground/paper\.py|
            src/fluxcal/ground/solver\.py|
            src/fluxcal/inflight/api\.py|
            src/fluxcal/inflight/budget\.py|
            src/fluxcal/inflight/events\.py|
            src/fluxcal/inflight/fit\.py|
            src/fluxcal/inflight/model\.py|
            src/fluxcal/inflight/params\.py|
            src/fluxcal/inflight/separate\.py|
            src/fluxcal/inflight/series\.py|
            src/fluxcal/io/__init__\.py|
            src/fluxcal/io/atomic\.py|
            src/fluxcal/io/bounds\.py|
            src/fluxcal/io/geomag\.py|
            src/fluxcal/io/guard\.py|
            src/fluxcal/io/iaga2002\.py|
            src/fluxcal/io/imagcdf\.py|
            src/fluxcal/io/jsontext\.py|
            src/fluxcal/io/limits\.py|
            src/fluxcal/io/tables\.py|
            src/fluxcal/io/tomlio\.py|
            src/fluxcal/natural/_data\.py|
            src/fluxcal/natural/_lm\.py|
            src/fluxcal/natural/_longrun\.py|
            src/fluxcal/natural/davis_smith\.py|
            src/fluxcal/natural/scalar\.py|
            src/fluxcal/observatory/_transforms\.py|
            src/fluxcal/observatory/absolutes\.py|
            src/fluxcal/observatory/adjusted\.py|
            src/fluxcal/observatory/apply\.py|
            src/fluxcal/observatory/baselines\.py|
            src/fluxcal/observatory/readings\.py|
            src/fluxcal/offsets/campaign\.py|
            src/fluxcal/offsets/fit\.py|
            src/fluxcal/offsets/model\.py|
            src/fluxcal/offsets/sensitivity\.py|
            src/fluxcal/paper\.py|
            src/fluxcal/pipeline/_kernels\.py|
            src/fluxcal/pipeline/_memory\.py|
            src/fluxcal/pipeline/chain\.py|
            src/fluxcal/pipeline/imap_l1a\.py|
            src/fluxcal/pipeline/l1\.py|
            src/fluxcal/pipeline/quality\.py|
            src/fluxcal/pipeline/readers\.py|
            src/fluxcal/pipeline/run\.py|
            src/fluxcal/pipeline/spin_reader\.py|
            src/fluxcal/pipeline/writers\.py|
            src/fluxcal/profile\.py|
            src/fluxcal/report/browser\.py|
            src/fluxcal/report/build\.py|
            src/fluxcal/report/coils\.py|
            src/fluxcal/report/ground\.py|
            src/fluxcal/report/html\.py|
            src/fluxcal/report/inflight\.py|
            src/fluxcal/report/natural\.py|
            src/fluxcal/report/numbers\.py|
            src/fluxcal/report/observatory\.py|
            src/fluxcal/report/offsets\.py|
            src/fluxcal/report/tables\.py|
            src/fluxcal/report/telemetry\.py|
            src/fluxcal/simulate/_truth\.py|
            src/fluxcal/simulate/coilmap\.py|
            src/fluxcal/simulate/ground\.py|
            src/fluxcal/simulate/samc\.py|
            src/fluxcal/simulate/scalar\.py|
            src/fluxcal/simulate/shield\.py|
            src/fluxcal/simulate/solarwind\.py|
            src/fluxcal/simulate/spinner\.py|
            src/fluxcal/simulate/telemetry\.py|
            src/fluxcal/spin/_data\.py|
            src/fluxcal/spin/fit\.py|
            src/fluxcal/spin/gradiometry\.py|
            src/fluxcal/spin/model\.py|
            src/fluxcal/store/layers\.py|
            src/fluxcal/store/sqlite\.py|
            tests/catalogue/_fixtures\.py|
            tests/catalogue/test_coils\.py|
            tests/catalogue/test_ground\.py|
            tests/catalogue/test_imap\.py|
            tests/catalogue/test_inflight\.py|
            tests/catalogue/test_natural\.py|
            tests/catalogue/test_observatory\.py|
            tests/catalogue/test_offsets\.py|
            tests/catalogue/test_pipeline\.py|
            tests/catalogue/test_reliability\.py|
            tests/catalogue/test_safety\.py|
            tests/catalogue/test_safety_limits\.py|
            tests/catalogue/test_spin\.py|
            tests/catalogue/test_store\.py|
            tests/catalogue/test_zz_catalogue\.py|
            tests/imap_fixtures\.py|
            tests/oracle/imap_l1cd_oracle\.py|
            tests/oracle/imap_mag_oracle\.py|
            tests/oracle/magpy_absolutes_oracle\.py|
            tests/reference/test_coils_paper\.py|
            tests/reference/test_ground_paper\.py|
            tests/reference/test_inflight_paper\.py|
            tests/reference/test_offsets_paper\.py|
            tests/strategies_coils\.py|
            tests/strategies_pipeline\.py|
            tests/unit/test_api_doc\.py|
            tests/unit/test_apply_calibration_json\.py|
            tests/unit/test_benchmarks\.py|
            tests/unit/test_calibration_model\.py|
            tests/unit/test_chi2_limits\.py|
            tests/unit/test_cli_grammar\.py|
            tests/unit/test_cli_help\.py|
            tests/unit/test_cli_info\.py|
            tests/unit/test_cli_progress\.py|
            tests/unit/test_cli_safety\.py|
            tests/unit/test_coils\.py|
            tests/unit/test_coils_cli\.py|
            tests/unit/test_coils_fit\.py|
            tests/unit/test_coils_sh\.py|
            tests/unit/test_demo\.py|
            tests/unit/test_documents\.py|
            tests/unit/test_driver\.py|
            tests/unit/test_example_in_memory\.py|
            tests/unit/test_examples\.py|
            tests/unit/test_geometry\.py|
            tests/unit/test_ground_fit\.py|
            tests/unit/test_ground_identifiability\.py|
            tests/unit/test_ground_linearity\.py|
            tests/unit/test_ground_model\.py|
            tests/unit/test_imap\.py|
            tests/unit/test_imap_igep\.py|
            tests/unit/test_imap_l1cd_oracle\.py|
            tests/unit/test_imap_l2\.py|
            tests/unit/test_imap_oracle\.py|
            tests/unit/test_import_graph\.py|
            tests/unit/test_inflight_budget\.py|
            tests/unit/test_inflight_cli\.py|
            tests/unit/test_inflight_events_reader\.py|
            tests/unit/test_inflight_fastpaths\.py|
            tests/unit/test_inflight_fit\.py|
            tests/unit/test_inflight_separate\.py|
            tests/unit/test_io\.py|
            tests/unit/test_lazy_imports\.py|
            tests/unit/test_natural_cli\.py|
            tests/unit/test_natural_offsets\.py|
            tests/unit/test_natural_offsets_stationarity\.py|
            tests/unit/test_natural_report\.py|
            tests/unit/test_natural_scalar\.py|
            tests/unit/test_natural_scalar_honest\.py|
            tests/unit/test_natural_scalar_solver\.py|
            tests/unit/test_observatory_absolutes\.py|
            tests/unit/test_observatory_adjusted\.py|
            tests/unit/test_observatory_cli\.py|
            tests/unit/test_observatory_formats\.py|
            tests/unit/test_observatory_magpy\.py|
            tests/unit/test_observatory_magpy_formats\.py|
            tests/unit/test_offsets\.py|
            tests/unit/test_offsets_cli\.py|
            tests/unit/test_offsets_drift\.py|
            tests/unit/test_offsets_temperature\.py|
            tests/unit/test_pipeline\.py|
            tests/unit/test_pipeline_io\.py|
            tests/unit/test_pipeline_model\.py|
            tests/unit/test_pipeline_paper\.py|
            tests/unit/test_profile\.py|
            tests/unit/test_readers_csv\.py|
            tests/unit/test_reliability_faults\.py|
            tests/unit/test_reliability_fuzz\.py|
            tests/unit/test_reliability_numerics\.py|
            tests/unit/test_report_build\.py|
            tests/unit/test_report_html\.py|
            tests/unit/test_selene_regression\.py|
            tests/unit/test_spin_calibration\.py|
            tests/unit/test_spin_cli\.py|
            tests/unit/test_spin_fit\.py|
            tests/unit/test_spin_gradiometry\.py|
            tests/unit/test_spin_model\.py|
            tests/unit/test_spin_store\.py|
            tests/unit/test_store\.py|
            tests/unit/test_store_layers\.py|
            tests/unit/test_truth_independent\.py|
            tests/unit/test_wheel_install\.py|
            tests/unit/test_write_behind\.py|
            tests/unit/test_writers_cdf\.py
          )$
      # mypy over the files of [tool.mypy] in pyproject.toml (the test environment's mypy and packages)
      # (no numpydoc validation hook: `numpydoc lint` 1.11 finds 4934 issues over src/fluxcal, 2140 of them
      # besides See Also, Examples and extended summaries: 628 without Returns, 597 undocumented parameters,
      # 426 functions without a docstring, private helpers included; it is left for its own issue)
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types_or: [python, pyi]
