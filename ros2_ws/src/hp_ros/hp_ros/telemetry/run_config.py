"""The run's configuration as an MCAP metadata record (a str -> str mapping), and back.

A log of the twin carries what is needed to score it offline: one MCAP metadata record
named :data:`RUN_CONFIG_RECORD` whose keys are

* ``vehicle``, ``strut``, ``design``, ``road``, ``run``: JSON objects of the matching
  :class:`hp_sim.config.TwinConfig` sections (``to_dict()``; floats round-trip exactly);
* ``optimizer`` (optional): JSON object of the optimiser's settings (algorithm, population,
  iterations, ...), kept as given;
* ``seed`` (optional): the run's seed as a decimal integer;
* anything else a caller adds, kept verbatim as text.

Every split file of a bag carries the same record.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from hp_sim.config import ConfigError, TwinConfig

__all__ = [
    "RUN_CONFIG_RECORD",
    "CONFIG_SECTIONS",
    "RunConfigRecord",
    "run_config_metadata",
    "parse_run_config",
]

#: Name of the MCAP metadata record that holds the run configuration.
RUN_CONFIG_RECORD = "hp_twin.run_config"
#: TwinConfig sections stored as JSON, in TwinConfig order.
CONFIG_SECTIONS = ("vehicle", "strut", "design", "road", "run")


def run_config_metadata(
    config: TwinConfig | None = None,
    *,
    optimizer: Mapping[str, Any] | None = None,
    seed: int | None = None,
    extra: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """The str -> str mapping that :class:`hp_bag.writer.BagWriter` stores for a run."""
    out: dict[str, str] = {}
    if config is not None:
        for name in CONFIG_SECTIONS:
            out[name] = json.dumps(getattr(config, name).to_dict(), sort_keys=True)
    if optimizer is not None:
        out["optimizer"] = json.dumps(dict(optimizer), sort_keys=True)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError("seed", seed, "an integer >= 0")
        out["seed"] = str(seed)
    for key, value in (extra or {}).items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise ConfigError(f"run config entry {key!r}", value, "text keys and text values")
        out[key] = value
    return out


@dataclass(frozen=True)
class RunConfigRecord:
    """A run configuration read back from a log.

    ``twin`` is built from the sections present (missing ones take their defaults, and
    are absent from ``sections``); ``raw`` is the record exactly as stored.
    """

    twin: TwinConfig
    sections: frozenset[str]
    optimizer: dict[str, Any] | None = None
    seed: int | None = None
    raw: dict[str, str] = field(default_factory=dict)

    def require(self, *names: str) -> TwinConfig:
        """``twin``, after checking that every section in ``names`` was stored."""
        missing = [n for n in names if n not in self.sections]
        if missing:
            raise ConfigError(
                f"{RUN_CONFIG_RECORD} metadata", sorted(self.sections),
                "a record with the sections " + ", ".join(names) + f" (missing: {', '.join(missing)})",
            )
        return self.twin


def parse_run_config(mapping: Mapping[str, str]) -> RunConfigRecord:
    """Inverse of :func:`run_config_metadata`; raises ConfigError naming a bad entry."""
    sections: dict[str, Any] = {}
    for name in CONFIG_SECTIONS:
        if name in mapping:
            sections[name] = _json(name, mapping[name], dict)
    twin = TwinConfig.from_dict(sections)
    optimizer = _json("optimizer", mapping["optimizer"], dict) if "optimizer" in mapping else None
    seed = None
    if "seed" in mapping:
        text = mapping["seed"].strip()
        if not text.isdigit():
            raise ConfigError(f"{RUN_CONFIG_RECORD}.seed", mapping["seed"], "a decimal integer >= 0")
        seed = int(text)
    return RunConfigRecord(twin, frozenset(sections), optimizer, seed, dict(mapping))


def _json(name: str, text: str, kind: type) -> Any:
    try:
        value = json.loads(text)
    except (TypeError, ValueError):
        raise ConfigError(f"{RUN_CONFIG_RECORD}.{name}", text, "a JSON object") from None
    if not isinstance(value, kind):
        raise ConfigError(f"{RUN_CONFIG_RECORD}.{name}", text, "a JSON object")
    return value
