"""Every shipped weights file has a card beside it, and the card names the file's sha256 (the first one it
quotes; later ones are predecessors)."""
from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pytest

WEIGHTS = sorted((Path(__file__).resolve().parents[1] / "agents" / "weights").glob("*.pt"))


def test_weights_are_shipped():
    assert {p.name for p in WEIGHTS} >= {"bfpp_cam_tiny.pt", "bfpp_lidar_tiny.pt", "tfpp_tiny.pt"}


@pytest.mark.parametrize("weights", WEIGHTS, ids=lambda p: p.name)
def test_card_names_the_file_sha256(weights):
    card = weights.with_suffix(".md")
    assert card.exists(), f"no card {card.name} for {weights.name}"
    quoted = re.findall(r"\b[0-9a-f]{64}\b", card.read_text())
    assert quoted, f"{card.name} quotes no sha256"
    assert quoted[0] == hashlib.sha256(weights.read_bytes()).hexdigest(), \
        f"{card.name} describes other weights than {weights.name}"
