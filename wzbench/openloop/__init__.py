"""wzbench.openloop: the paper's open-loop metrics (docs/dataset.md) on annotation JSON in the paper's schema.

    from wzbench.openloop import evaluate_dirs, evaluate_frames, OpenLoopEvaluator
    summary = evaluate_dirs("preds/", "data/annotations/")   # dict; format_table(summary) -> str
"""
from wzbench.openloop.metrics import (N_SAMPLES, PRIMARY, THRESHOLDS, OpenLoopEvaluator, command_compatible,
                                      cost_matrix, evaluate_frames, format_table, greedy_match, prf)
from wzbench.openloop.io import evaluate_dirs, pair_files

__all__ = ["N_SAMPLES", "PRIMARY", "THRESHOLDS", "OpenLoopEvaluator", "command_compatible", "cost_matrix",
           "evaluate_dirs", "evaluate_frames", "format_table", "greedy_match", "pair_files", "prf"]
