"""The agent's one config channel: registry defaults < ``--agent-config JSON|FILE`` (``make bench AGENT_CONFIG=..``)
< documented environment overrides, merged into ONE dict that builds the agent (``from_config``), is checked by
its ``check_config`` and names its weights (``weights_files``). docs/running.md lists the keys of each agent.

An agent class may declare ``CONFIG_ENV = {"weights": "WZBENCH_..."}``: a set variable overrides that key and
says so on stdout, once per merge (the older way of choosing weights, kept for existing scripts).
"""
from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

from wzbench.errors import InputError


def parse_agent_config(text: str | None) -> dict:
    """--agent-config: a JSON object inline (text starting with '{' or '[') or the path of a file holding one."""
    if text is None:
        return {}
    inline = text.lstrip()[:1] in ("{", "[")
    source = "--agent-config" if inline else text
    if not text.strip():
        raise InputError("--agent-config", "''", "empty (a JSON object, or the path of a file holding one)")
    try:
        data = json.loads(text if inline else Path(text).read_text())
    except OSError as exc:
        raise InputError(text, "<file>", f"cannot read agent config ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise InputError(source, f"<json line {exc.lineno}>", f"not valid JSON ({exc.msg})") from None
    if not isinstance(data, dict):
        raise InputError(source, "<root>", "the agent config must be a JSON object")
    return data


def env_overrides(cls, config: Mapping, environ: Mapping | None = None, announce: bool = True) -> dict:
    """The keys of `config` that the class's documented ``CONFIG_ENV`` variables override, printing each override."""
    environ = os.environ if environ is None else environ
    table = getattr(cls, "CONFIG_ENV", None) or {}
    out = {}
    for key, name in table.items():
        value = environ.get(name)
        if value:
            out[key] = value
            if announce:
                was = f" (was {config[key]!r})" if key in config else ""
                print(f"wzbench: {name}={value} overrides agent config {key!r}{was}", flush=True)
    return out


def merge_agent_config(cls, defaults: Mapping, overrides: Mapping | None = None,
                       environ: Mapping | None = None, announce: bool = True) -> dict:
    """defaults < overrides (--agent-config) < the class's documented environment overrides."""
    config = dict(defaults)
    config.update(overrides or {})
    config.update(env_overrides(cls, config, environ, announce))
    return config


def check_config_keys(config: Mapping, allowed, agent: str) -> None:
    """InputError for the first key of `config` not in `allowed` (for agents' ``check_config`` hooks)."""
    for key in config:
        if key not in allowed:
            names = ", ".join(sorted(allowed)) or "none"
            raise InputError("--agent-config", str(key), f"not a config key of {agent} (allowed: {names})")


def absolute_paths(config, base: str | os.PathLike):
    """`config` with every string value that names an existing file or folder relative to `base` made absolute
    (nested dicts and lists too; nothing else changes). An isolated agent's working directory is its scratch
    folder, so paths given relative to where `wzbench run` started are resolved there, as the user meant them."""
    if isinstance(config, Mapping):
        return {k: absolute_paths(v, base) for k, v in config.items()}
    if isinstance(config, list):
        return [absolute_paths(v, base) for v in config]
    if isinstance(config, str) and config and len(config) < 4096 and "\n" not in config \
            and not os.path.isabs(config) and os.path.exists(os.path.join(base, config)):
        return os.path.abspath(os.path.join(base, config))
    return config
