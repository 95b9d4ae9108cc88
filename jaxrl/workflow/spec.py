"""The run spec: everything that determines a run's results, stored as ``config.yaml``."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from jaxrl.workflow.summary import plain


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """Everything that determines a run's results (stored as ``config.yaml``)."""

    algo: str
    env: str
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    num_seeds: int = 1
    seed: int = 0
    grid: dict[str, tuple[float, ...]] = dataclasses.field(default_factory=dict)
    segment_updates: int | None = None  # updates per jitted call (None: automatic)
    fused: bool = False  # one call per chunk, no checkpoints
    chunk_size: int | None = None  # runs per chunk (None: as many as fit)
    eval_every: int = 0  # greedy-policy evaluation every N updates (0: none)
    eval_episodes: int = 0  # episodes per evaluation
    config: dict[str, Any] = dataclasses.field(default_factory=dict)  # every config field

    def to_dict(self) -> dict[str, Any]:
        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def fingerprint(self) -> str:
        """Hash of everything that determines the results (and the carry's layout)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_yaml(self) -> str:
        header = (
            "# jaxrl run config. Re-run with: jaxrl train --config THIS_FILE\n"
            "# (command-line flags override these values)\n"
        )
        return header + yaml.safe_dump(self.to_dict(), sort_keys=False)


SPEC_KEYS = tuple(f.name for f in dataclasses.fields(RunSpec))


def diff_specs(a: Mapping[str, Any], b: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Dotted names of the entries that differ between two spec dicts."""
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key, "<missing>"), b.get(key, "<missing>")
        if isinstance(va, dict) and isinstance(vb, dict):
            out += diff_specs(va, vb, f"{prefix}{key}.")
        elif va != vb:
            out.append(f"{prefix}{key}: {va!r} != {vb!r}")
    return out


def load_config_file(path: str | os.PathLike) -> dict[str, Any]:
    """Read a YAML (or ``.toml``) run config; unknown top-level keys raise ``ValueError``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"Config file {path} does not exist")
    try:
        if path.suffix == ".toml":
            import tomllib

            data = tomllib.loads(path.read_text())
        else:
            data = yaml.safe_load(path.read_text())
    except Exception as exc:
        kind = "TOML" if path.suffix == ".toml" else "YAML"
        raise ValueError(f"Config file {path} is not valid {kind}: {exc}") from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ValueError(f"Config file {path} must hold a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise ValueError(
            f"Config file {path}: unknown key(s) {', '.join(map(repr, unknown))}; "
            f"known: {', '.join(SPEC_KEYS)} (algorithm fields go under 'config:')"
        )
    for key in ("env_kwargs", "grid", "config"):
        if data.get(key) is not None and not isinstance(data[key], dict):
            raise ValueError(f"Config file {path}: {key!r} must be a mapping")
    return data


__all__ = ["SPEC_KEYS", "RunSpec", "diff_specs", "load_config_file"]
