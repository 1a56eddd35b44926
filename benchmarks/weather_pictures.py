"""The pictures of docs/weather.md: `wzbench sensors preview` under each closed-loop weather, `carla` left,
`physical` right, the camera in one picture and the LiDAR bird's-eye view by semantic tag in the other.

    python benchmarks/weather_pictures.py [--layout town03_lane_shift_return_02] [--time 5] [--speed 12]
                                          [--out docs/img] [--seed 0]

`--time` and `--speed` are the preview's (wzbench.sensors.preview): the traffic drives for `--time` seconds,
then the ego, at the preview pose, moves at `--speed` m/s, so the physical camera's motion blur, drops, spray,
traffic low beams and glare show. Writes OUT/weather_camera_carla_vs_physical.png and
OUT/weather_lidar_bev_carla_vs_physical.png.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

WEATHERS = ("clear_day", "foggy_dusk", "storm_night")
MODELS = ("carla", "physical")
PICTURES = {"camera.png": ("weather_camera_carla_vs_physical.png", 384),
            "lidar_bev_semantic.png": ("weather_lidar_bev_carla_vs_physical.png", 384)}
GAP, HEAD = 10, 20  # px between panels; the column titles' row


def grid(panels: dict, width: int):
    """One picture of panels[(weather, model)] (PIL images), weathers down, models across, each scaled to
    `width` px wide; column titles on top, the weather in yellow at each row's top left."""
    from PIL import Image, ImageDraw

    scaled = {k: im.convert("RGB").resize((width, round(im.height * width / im.width)), Image.LANCZOS)
              for k, im in panels.items()}
    h = max(im.height for im in scaled.values())
    out = Image.new("RGB", (len(MODELS) * width + GAP * (len(MODELS) - 1), HEAD + len(WEATHERS) * (h + GAP) - GAP),
                    "white")
    draw = ImageDraw.Draw(out)
    for j, model in enumerate(MODELS):
        x = j * (width + GAP)
        draw.text((x + width // 2, HEAD // 2), model, fill="black", anchor="mm")
        for i, weather in enumerate(WEATHERS):
            y = HEAD + i * (h + GAP)
            out.paste(scaled[(weather, model)], (x, y))
            if j == 0:
                draw.text((x + 4, y + 4), weather, fill=(255, 230, 0))
    return out


def main(argv=None) -> int:
    from PIL import Image

    from wzbench.sensors.preview import run_preview

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layout", default="town03_lane_shift_return_02")
    ap.add_argument("--time", type=float, default=5.0, help="seconds the traffic drives first (default 5)")
    ap.add_argument("--speed", type=float, default=12.0, help="the ego's speed at the pose, m/s (default 12)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "docs" / "img"))
    args = ap.parse_args(argv)
    panels: dict = {name: {} for name in PICTURES}
    with tempfile.TemporaryDirectory() as tmp:
        for weather in WEATHERS:
            for model in MODELS:
                folder = Path(tmp) / f"{weather}_{model}"
                run_preview(args.layout, weather, folder, seed=args.seed, weather_model=model, time_s=args.time,
                            speed=args.speed)
                for name in PICTURES:
                    with Image.open(folder / name) as im:
                        panels[name][(weather, model)] = im.copy()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, (target, width) in PICTURES.items():
        grid(panels[name], width).save(out / target, optimize=True)
        print(out / target)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
