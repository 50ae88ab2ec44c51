"""Parameter studies: ``flexsim sweep`` (grid, zip or random sample over scenario keys).

A sweep is read, planned, integrated, stored and run by one module each; each module imports
only those above it in this list (no cycles), and nothing private of another:

``flexsim.sweep.spec``     the definition: value specs (``VarySpec``, ``parse_spec``), the study
                           (``SweepDef``, ``load_sweep``), its identity (``sweep_hash``) and the
                           copy stored in summary.h5 for ``--resume`` without ``--vary``
``flexsim.sweep.values``   the varied numbers as arrays: checked against the schema's
                           bounds and rules, put into the validated first case's spec
``flexsim.sweep.plan``     every case validated and built (``plan_cases``), grouped by
                           structure (``structure_key``) and stacked into batches
                           (``make_batches``, ``plan_batches``); how each kind of run is
                           batched
``flexsim.sweep.kernel``   a batch integrated and each case reduced to its metrics
                           (``run_batch_task``); the table of metrics; divergence isolation
``flexsim.sweep.store``    every row and its writing to summary.h5 / summary.csv
                           (``SummaryStore``), ``read_summary``
``flexsim.sweep.plots``    the figures (``plot_sweep``)
``flexsim.sweep.execute``  ``run_sweep``: the output folder, this process, a local process pool
                           or Dask, progress, Ctrl-C, ``--verify``, the plots

Every name that code outside the package uses is importable from ``flexsim.sweep`` itself.
"""

from __future__ import annotations

from flexsim.results.metrics import (  # (METRICS and friends: part of this package's API)
    CHAIN_METRICS,
    FLAGS,
    METRICS,
    SMALL_MOTION_LIMIT,  # max |tip| / L of the fitted rule
    canonical_metric,
    is_metric,
    metric_unit,
)
from flexsim.sweep.execute import SweepInterrupted, SweepReport, run_sweep
from flexsim.sweep.kernel import (
    BatchResult,
    run_batch_task,
    run_chain_task,
    run_group_task,
    run_single_task,
)
from flexsim.sweep.plan import (
    DEFAULT_BATCH,
    HISTORY_BATCH,
    KINDS,
    AnyBatch,
    Batch,
    Case,
    ChainBatch,
    GroupBatch,
    case_data,
    make_batch,
    make_batches,
    make_chain_batch,
    plan_batches,
    plan_cases,
    structure_key,
)
from flexsim.sweep.plots import plot_sweep
from flexsim.sweep.spec import (
    DEFAULT_PLOTS,
    DEFINITION_FORMAT,
    SweepDef,
    VarySpec,
    default_out_dir,
    load_sweep,
    parse_spec,
    parse_vary,
)
from flexsim.sweep.store import SummaryStore, read_summary

_case_data = case_data   # the old private name (tests/test_sweep.py imports it)

__all__ = [
    "AnyBatch", "Batch", "BatchResult", "CHAIN_METRICS", "Case", "ChainBatch", "DEFAULT_BATCH",
    "DEFAULT_PLOTS", "DEFINITION_FORMAT", "FLAGS", "GroupBatch", "HISTORY_BATCH", "KINDS",
    "METRICS", "SMALL_MOTION_LIMIT", "SummaryStore", "SweepDef", "SweepInterrupted",
    "SweepReport", "VarySpec", "canonical_metric", "case_data", "default_out_dir", "is_metric",
    "load_sweep", "make_batch", "make_batches", "make_chain_batch", "metric_unit",
    "parse_spec", "parse_vary", "plan_batches", "plan_cases", "plot_sweep", "read_summary",
    "run_batch_task", "run_chain_task", "run_group_task", "run_single_task", "run_sweep",
    "structure_key",
]
