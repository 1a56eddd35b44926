"""The agent registry: a name (``expert``, ``bfpp_cam``, ...) or ``path/to/file.py[:ClassName]`` -> :class:`AgentSpec`.

Modules are imported only when a name is resolved; every loaded class is checked against the agent contract
(wzbench.api.contract) so that a class that cannot drive fails with one line before any route runs.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path

from wzbench.api.config import merge_agent_config
from wzbench.api.contract import contract_problem
from wzbench.errors import InputError

# name -> ("module:Class", default config). Modules are imported only when a name is resolved.
REGISTRY: dict[str, tuple[str, dict]] = {
    "expert": ("agents.expert:ExpertAgent", {}),
    "map_follower": ("agents.map_follower:MapFollowerAgent", {}),
    "bfpp_cam": ("agents.bfpp.agent:BFPPCameraAgent", {}),
    "bfpp_lidar": ("agents.bfpp.agent:BFPPCameraLidarAgent", {}),
    "bf_distinct": ("agents.bf.agent:BFDistinctAgent", {}),
    "bf_integrated": ("agents.bf.agent:BFIntegratedAgent", {}),
    "tfpp_style": ("agents.tfpp.agent:TFPPAgent", {}),
    "rules": ("agents.rules:RulesAgent", {}),
    "rules_hull": ("agents.rules:RulesAgent", {"grouping": "hull"}),
    "leaderboard": ("agents.leaderboard:LeaderboardAdapter", {}),
}
ALIASES = {"bfpp_camlidar": "bfpp_lidar"}  # older names, resolved to the registry name they stand for


@dataclass(frozen=True)
class AgentSpec:
    """A resolved agent: picklable (workers re-import it), with its class loaded on demand."""

    name: str  # registry name or the path:Class text
    target: str  # "package.module:Class" or "/abs/path/file.py:Class"
    defaults: dict = field(default_factory=dict)

    @property
    def is_file(self) -> bool:
        """True for an agent file (``path/to/file.py[:Class]``): the user's code, not the project's."""
        return self.target.rpartition(":")[0].endswith(".py")

    def prepare(self, overrides: dict | None) -> tuple[dict, list[Path]]:
        """Before any route: the agent's config dict (checked by its class) and its weights files."""
        config = self.config(overrides)
        self.check_config(config)
        return config, self.weights_files(config)

    def load_class(self):
        module_ref, _, cls_name = self.target.rpartition(":")
        if module_ref.endswith(".py"):
            return self._load_file_class(Path(module_ref), cls_name)
        else:
            try:
                module = importlib.import_module(module_ref)
            except ModuleNotFoundError as exc:
                raise InputError("--agent", self.name,
                                 f"module {module_ref} is not available ({exc.name} not found)") from None
        cls = getattr(module, cls_name, None)
        if cls is None or not callable(cls):
            raise InputError("--agent", self.name, f"{module_ref} has no class {cls_name!r}")
        return checked(cls, self.name)

    def _load_file_class(self, path: Path, cls_name: str):
        """A class from an agent file: native as is; a Leaderboard 2.0 AutonomousAgent subclass (named, or the
        file's get_entry_point()) wrapped in agents.leaderboard's adapter (docs/leaderboard.md)."""
        from wzbench.lbcompat import is_leaderboard_class, load_agent_module

        try:
            module = load_agent_module(path)
        except KeyboardInterrupt:
            raise
        except SystemExit as exc:  # sys.exit() at import: the module refused to load, not the user's Ctrl-C
            raise InputError("--agent", self.name, f"importing {path} failed: it called sys.exit({exc.code!r})") \
                from None
        except BaseException as exc:  # noqa: BLE001 - any other escape from the import is the file's fault
            text = (str(exc).splitlines() or [""])[0][:300]  # one line
            raise InputError("--agent", self.name, f"importing {path} failed: {type(exc).__name__}: {text}") from None
        if not cls_name:
            entry = getattr(module, "get_entry_point", None)
            if not callable(entry):
                raise InputError("--agent", self.name, f"{path} has no get_entry_point(); name the class as "
                                 f"{path}:ClassName")
            cls_name = str(entry())
        cls = getattr(module, cls_name, None)
        if cls is None or not callable(cls):
            raise InputError("--agent", self.name, f"{path} has no class {cls_name!r}")
        if is_leaderboard_class(cls):
            return checked(importlib.import_module("agents.leaderboard").make_adapter(path, cls_name), self.name)
        return checked(cls, self.name)

    def config(self, overrides: dict | None = None, announce: bool = True) -> dict:
        """The agent's one config dict: registry defaults < `overrides` (--agent-config) < the class's documented
        environment overrides (wzbench.api.config, each printed when `announce`)."""
        return merge_agent_config(self.load_class(), self.defaults, overrides, announce=announce)

    def check_config(self, config: dict) -> None:
        """Run the class's optional ``check_config(config)`` classmethod once, before any route: it checks the
        keys it takes and the files they name (weights ...) and raises InputError; any other exception it raises
        is reported as one too. A class without the hook accepts any config."""
        hook = getattr(self.load_class(), "check_config", None)
        if hook is None:
            return
        try:
            hook(dict(config))
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - a bad config is the user's input, never a traceback
            raise InputError("--agent-config", self.name, f"{type(exc).__name__}: {exc}") from None

    def weights_files(self, config: dict) -> list[Path]:
        """The weights files the agent drives with, from the class's optional ``weights_files(config)``
        classmethod (recorded with their sha256 in the run's provenance); [] without the hook."""
        hook = getattr(self.load_class(), "weights_files", None)
        return [Path(p) for p in hook(dict(config))] if hook is not None else []


def resolve_agent(name: str, load: bool = True) -> AgentSpec:
    """Registry name or ``path/to/file.py:ClassName`` -> AgentSpec; raises InputError naming the choices.

    The class is imported here once, so a bad name fails before any route runs; with ``load=False`` an agent
    file is not imported here (the runner checks it in an agent host process, apart from the judge: its
    module-level code is the agent's).
    """
    if not isinstance(name, str) or not name:
        raise InputError("--agent", repr(name), f"expected a registered name ({', '.join(REGISTRY)}) or file.py:Class")
    name = ALIASES.get(name, name) if isinstance(name, str) else name
    if name in REGISTRY:
        target, defaults = REGISTRY[name]
        spec = AgentSpec(name, target, dict(defaults))
    elif name.endswith(".py") or ":" in name and name.rpartition(":")[0].endswith(".py"):
        path_text, _, cls_name = name.rpartition(":") if not name.endswith(".py") else (name, "", "")
        path = Path(path_text).expanduser().resolve()
        if not path.is_file():
            raise InputError("--agent", name, f"file {path_text} does not exist")
        if cls_name and not cls_name.isidentifier():
            raise InputError("--agent", name, f"{cls_name!r} is not a class name")
        spec = AgentSpec(name, f"{path}:{cls_name}", {})
        if not load:
            return spec
    else:
        raise InputError("--agent", name,
                         f"unknown agent (allowed: {', '.join(REGISTRY)}, path/to/file.py:ClassName or "
                         "path/to/file.py)")
    spec.load_class()
    return spec


def checked(cls, name: str):
    """`cls` if it satisfies the agent contract, else InputError naming the agent and the missing part."""
    problem = contract_problem(cls)
    if problem:
        raise InputError("--agent", name, f"not a wzbench agent: {problem} (docs/contracts.md)")
    return cls
