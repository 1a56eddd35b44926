"""BF: Swin backbone, parameter counts, output shapes, decoding and the BF agent's entities."""
from __future__ import annotations

import numpy as np
import pytest

import torch  # noqa: E402  (a hard dependency: never skip)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


from agents.bf.decode import decode, trajectory_entities  # noqa: E402
from agents.bf.model import (BF, VARIANTS, denormalise_coefficients, eval_normalised, make_config,  # noqa: E402
                             normalise_coefficients, parameter_count)
from agents.bf.swin import SwinBackbone, shift_mask, window_partition, window_reverse  # noqa: E402
from wzbench.wave.schema import poly_eval  # noqa: E402


def test_swin_t_backbone_has_the_reference_parameter_count():
    assert parameter_count(SwinBackbone(96, (2, 2, 6, 2), (3, 6, 12, 24), 7)) == pytest.approx(27.52e6, rel=0.002)


def test_paper_and_tiny_configs_parameter_counts():
    full = {v: parameter_count(BF(make_config("full", v))) for v in VARIANTS}
    tiny = {v: parameter_count(BF(make_config("tiny", v))) for v in VARIANTS}
    assert 30e6 < full["integrated"] < full["distinct"] < 33e6
    assert 3.0e6 < tiny["integrated"] < tiny["distinct"] < 3.5e6


def test_windows_round_trip_and_shift_mask_blocks_wrapped_regions():
    x = torch.randn(2, 14, 21, 5)
    assert torch.equal(window_reverse(window_partition(x, 7), 7, 14, 21), x)
    m = shift_mask(14, 14, 7, 3)
    assert m.shape == (4, 49, 49)
    assert float(m[0].abs().sum()) == 0.0  # the top-left window holds one region
    assert float(m[-1].min()) == -100.0


def test_backbone_accepts_non_multiple_sizes():
    feats = SwinBackbone(16, (2, 2, 2, 2), (1, 2, 2, 4), 7)(torch.randn(1, 3, 108, 192))
    assert [tuple(f.shape[1:]) for f in feats] == [(16, 27, 48), (32, 14, 24), (64, 7, 12), (128, 4, 6)]


@pytest.mark.parametrize("variant", VARIANTS)
def test_output_shapes(variant):
    cfg = make_config("tiny", variant)
    m = BF(cfg).eval()
    with torch.no_grad():
        out = m(torch.zeros(2, 3, 108, 192))
    s = cfg.n_slots
    assert out["type"].shape == (2, s, 3 if variant == "integrated" else 2)
    assert out["coef"].shape == (2, s, 4) and out["range"].shape == (2, s, 2) and out["obj"].shape == (2, s)
    assert float(out["range"].min()) >= 0 and float(out["range"].max()) <= 100
    if variant == "distinct":
        k = cfg.n_traj
        assert out["traj_coef"].shape == (2, k, 4) and out["traj_range"].shape == (2, k, 2)
        assert out["traj_logit"].shape == (2, k)
    else:
        assert "traj_coef" not in out


def test_coefficient_normalisation_round_trips_and_evaluates_like_the_schema():
    co = torch.tensor([[-2.5e-7, -1.6e-3, 0.076, 2.34]], dtype=torch.float64)
    cn = normalise_coefficients(co)
    assert torch.allclose(denormalise_coefficients(cn), co)
    x = torch.tensor([[0.0, 10.0, 45.0, 70.0]], dtype=torch.float64)
    assert np.allclose(eval_normalised(cn, x).numpy()[0], poly_eval(co[0].tolist(), x[0].numpy()))


@pytest.mark.parametrize("variant", VARIANTS)
def test_decode_gives_schema_curves_and_at_least_one_trajectory(variant):
    torch.manual_seed(0)
    m = BF(make_config("tiny", variant)).eval()
    with torch.no_grad():
        out = m(torch.randn(1, 3, 108, 192))
    out["obj"][0, :3] = 10.0
    res = decode(out, 0, variant)
    trajs = [b for b in res if b["boundary_type"] == "driving_center_line"]
    assert trajs and all(len(b["coefficients"]) == 4 and b["y_range"][0] <= b["y_range"][1] for b in res)
    assert sum(t["score"] for t in trajs) <= 1.0 + 1e-6
    ents = trajectory_entities(res)
    assert 1 <= len(ents) <= 2 and ents[0]["y"].shape == (38,)
    from agents.bfpp.decode import select_option

    assert select_option(ents, "LANEFOLLOW") is not None


def test_registry_has_the_bf_agents():
    from wzbench.api import REGISTRY

    assert REGISTRY["bf_distinct"][0] == "agents.bf.agent:BFDistinctAgent"
    assert REGISTRY["bf_integrated"][0] == "agents.bf.agent:BFIntegratedAgent"


def test_agents_load_their_variant(tmp_path, monkeypatch):
    from agents.bf.agent import BFDistinctAgent, BFIntegratedAgent
    from wzbench.api import resolve_agent
    from wzbench.errors import InputError

    for cls, variant in ((BFDistinctAgent, "distinct"), (BFIntegratedAgent, "integrated")):
        cfg = make_config("tiny", variant, embed_dim=8, heads=(1, 1, 1, 1), d_model=32, ffn=64, adapter_dim=8,
                          attn_heads=2)
        path = tmp_path / f"{variant}.pt"
        torch.save({"config": cfg.to_dict(), "model": BF(cfg).state_dict()}, path)
        agent = cls.from_config({"weights": str(path)})
        assert agent.model.cfg.variant == variant and agent.sensors()[0].width == 192
        ents = agent.predict(np.zeros((108, 192, 4), np.uint8))
        assert 1 <= len(ents) <= 2 and ents[0]["type"] == "trajectory"
        with pytest.raises(InputError):
            cls.from_config({"weights": str(tmp_path / "missing.pt")})
        # the documented environment override still names the weights, through the one config dict
        monkeypatch.setenv(f"WZBENCH_BF_{variant.upper()}_WEIGHTS", str(path))
        spec = resolve_agent(f"bf_{variant}")
        config = spec.config({})
        assert config == {"weights": str(path)} and spec.weights_files(config) == [path]
