"""The config hooks of an agent that drives with a weights file (BF++, BF, TF++): its config keys are `weights`
(and `backend`), checked before any route, recorded in the run's provenance and used to build the agent
(wzbench.api.config: the one config dict)."""
from __future__ import annotations

from pathlib import Path

from agents.onnx_backend import resolve_backend
from wzbench.api.config import check_config_keys


class WeightsConfig:
    """Mixin: ``from_config`` / ``check_config`` / ``weights_files`` from ``CONFIG_KEYS`` and :meth:`weights_path`."""

    CONFIG_KEYS: tuple[str, ...] = ("weights", "backend")
    CONFIG_ENV: dict[str, str] = {}  # documented environment overrides of config keys

    @classmethod
    def weights_path(cls, weights: str | None) -> Path:
        """The weights file for the config's `weights` (None: the shipped file); InputError when missing."""
        raise NotImplementedError

    @classmethod
    def from_config(cls, config: dict):
        return cls(**{key: config.get(key) for key in cls.CONFIG_KEYS})

    @classmethod
    def check_config(cls, config: dict) -> None:
        """Before any route: only the class's keys, the weights file exists and the backend name is known."""
        check_config_keys(config, cls.CONFIG_KEYS, cls.__name__)
        cls.weights_path(config.get("weights"))
        if "backend" in cls.CONFIG_KEYS:
            resolve_backend(config.get("backend"))

    @classmethod
    def weights_files(cls, config: dict) -> list[Path]:
        return [cls.weights_path(config.get("weights"))]
