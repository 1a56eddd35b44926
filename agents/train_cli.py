"""`wzbench-train`: the training tools of the shipped models in one command line (kept outside `wzbench` so the
harness never imports agents). Each model's module adds its own sub-command:

    wzbench-train bfpp ...          agents.bfpp.train    BF++-Camera / BF++-Camera+LiDAR
    wzbench-train bf ... / finetune agents.bf.train      BF-IntegratedPlanner / BF-DistinctPlanner, fine-tuning
    wzbench-train bf-ablation ...   agents.bf.ablation   the BF ablation table and plots
    wzbench-train tfpp ...          agents.tfpp.train    the TF++-style baseline
    wzbench-train calibrate ...     agents.bfpp.calibrate  BF++ decode thresholds on the training split
    wzbench-train predict ...       agents.bfpp.predict  BF++ predictions for `wzbench openloop eval`
    wzbench-train quantize ...      agents.bfpp.quantize the int8 ONNX graph of BF++ weights (backend onnx_int8)

docs/bfpp.md and docs/baselines.md give the commands that made the shipped weights.
"""
from __future__ import annotations

import sys

from agents.bf import ablation as bf_ablation
from agents.bf import train as bf_train
from agents.bfpp import calibrate as bfpp_calibrate
from agents.bfpp import predict as bfpp_predict
from agents.bfpp import quantize as bfpp_quantize
from agents.bfpp import train as bfpp_train
from agents.tfpp import train as tfpp_train
from wzbench.cli import OneLineParser, dispatch

TOOLS = ("predict", "calibrate", "quantize")  # top-level commands; everything else is `train <model>`


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="wzbench-train", description="train wzbench models")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    train = sub.add_parser("train", help="train a model (bfpp, bf, finetune, bf-ablation, tfpp)")
    models = train.add_subparsers(dest="model", required=True, parser_class=OneLineParser)
    for module in (bfpp_train, bf_train, bf_ablation, tfpp_train):
        module.add_parser(models)
    bfpp_predict.add_parser(sub)
    bfpp_calibrate.add_parser(sub)
    bfpp_quantize.add_quantize_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """`wzbench-train MODEL ...` (the `train` word may be left out), `wzbench-train predict|calibrate|quantize ...`."""
    argv = list(argv if argv is not None else sys.argv[1:])
    if argv[:1] != ["train"] and argv[:1] not in ([t] for t in TOOLS) and argv[:1] not in (["-h"], ["--help"]):
        argv = ["train", *argv]
    return dispatch(build_parser().parse_args(argv), "wzbench-train")


if __name__ == "__main__":
    raise SystemExit(main())
