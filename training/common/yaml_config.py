"""The shipped YAML configurations of the benchmark and the robustness sweep, and their ``--set`` overrides.

| name | what |
|------|------|
| :data:`CONFIG_DIR` | ``training/configs/``, where ``<kind>_<name>.yml`` files are shipped |
| :func:`config_path` | the YAML file of a shipped name of a kind, or a path as given |
| :func:`config_names` | the shipped names of a kind |
| :func:`read_config` | a config file's mapping (one ``ValueError`` naming the file for a missing, unreadable or non-mapping file) |
| :func:`parse_override` | ``key=value`` of ``--set``, the value read as YAML |
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["CONFIG_DIR", "config_path", "config_names", "read_config", "parse_override"]

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
"""``training/configs/``."""


def config_path(kind: str, name_or_path: str) -> Path:
    """``training/configs/<kind>_<name>.yml`` for a name, or ``name_or_path`` itself when it has a suffix."""
    path = Path(name_or_path)
    return CONFIG_DIR / f"{kind}_{name_or_path}.yml" if not path.suffix else path


def config_names(kind: str) -> list[str]:
    """The shipped configurations of ``kind`` (``training/configs/<kind>_<name>.yml``)."""
    return sorted(p.stem.removeprefix(f"{kind}_") for p in CONFIG_DIR.glob(f"{kind}_*.yml"))


def read_config(kind: str, name_or_path: str) -> dict[str, Any]:
    """The mapping of a ``kind`` config (a shipped name or a YAML path), a fresh copy the caller may edit."""
    path = config_path(kind, name_or_path)
    if not path.is_file():
        raise ValueError(
            f"no {kind} config {name_or_path!r} (looked for {path}; shipped: {', '.join(config_names(kind))})"
        )
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not readable YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: a {kind} config is a mapping of keys")
    return doc


def parse_override(override: str) -> tuple[str, Any]:
    """``(key, value)`` of a ``--set key=value``, the value read as YAML (``ValueError`` otherwise)."""
    if "=" not in override:
        raise ValueError(f"--set needs key=value, got {override!r}")
    key, text = override.split("=", 1)
    try:
        return key, yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"--set {key}: the value is not YAML ({str(exc).splitlines()[0]})") from None
