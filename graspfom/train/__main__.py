"""``python -m graspfom.train --data D --out O [--preset gfom-S] [--model K=4] [--steps N] ...`` (also under torchrun).

Every :class:`~graspfom.train.TrainConfig` field is a flag; ``--model FIELD=VALUE`` (repeatable) sets a
:class:`~graspfom.model.ModelConfig` field on top of the preset (``K``, ``T_max``, ``N_ref`` or the field
names); ``--resume`` continues ``O/checkpoint.pt``.
"""

from __future__ import annotations

import argparse
from dataclasses import MISSING, fields

from graspfom.model import MODEL_PRESETS
from graspfom.train.config import LR_SCHEDULES, TrainConfig, parse_model_overrides
from graspfom.train.trainer import train


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m graspfom.train", description=__doc__.split("\n")[0])
    for f in fields(TrainConfig):
        if f.name == "model":
            parser.add_argument("--model", dest="model", action="append", default=[], metavar="FIELD=VALUE",
                                help="a ModelConfig field on top of the preset (repeatable): K=4, T_max=40, ...")
            continue
        flag = "--" + f.name.replace("_", "-")
        kind = type(f.default) if f.default is not MISSING else str
        kwargs = {"required": True} if f.default is MISSING else {"default": f.default}
        if f.name == "preset":
            kwargs["choices"] = sorted(MODEL_PRESETS)
        if f.name == "lr_schedule":
            kwargs["choices"] = list(LR_SCHEDULES)
        parser.add_argument(flag, dest=f.name, type=kind, **kwargs)
    parser.add_argument("--resume", action="store_true", help="continue OUT/checkpoint.pt up to --steps")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = vars(build_parser().parse_args(argv))
    resume = args.pop("resume")
    args["model"] = parse_model_overrides(args["model"], args["preset"])
    result = train(TrainConfig(**args), resume=resume)
    print(f"finished step {result.step}; model at {result.out / 'model.pt'}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
