"""Shipped design records: the nominal-model searches of ``examples/designs/`` that give the shipped arms' default
DSC knobs (``RunSpec.dsc.knobs = "auto"``, :func:`fjr_mujoco.run.plan_run`).

A record (written by ``tools/ship_designs.py`` through :func:`fjr_mujoco.rule_search.ship_record`) holds what the
search chose for one run of one model, and a key: a digest of every option of that run (but the model's name, the
duration and the two knobs it chooses) and of the compiled nominal model. A run takes the record's knobs only when
its own key is the record's, so a choice is never applied to another task, rate, rating or an edited model. This
module reads records; it never simulates (the search lives in :mod:`fjr_mujoco.rule_search`).
"""

from __future__ import annotations

import hashlib
import json

from fjr_mujoco.errors import ConfigError
from fjr_mujoco.memo import model_digest

#: The folder of ``examples/`` holding the records, one JSON file each
DESIGNS = "designs"
#: not part of what a search is for: the model's name (its digest is), the duration (the search has its horizon),
#: the two knobs it chooses, and how the loop is run and recorded (the backends agree, the record does not steer)
_IGNORED = ("model", "duration", "knobs", "link_bandwidth", "bias_rate", "backend", "record_every", "record_rate",
            "max_steps")


def ship_ident(spec, robot) -> dict:
    """What a record is the search of, as JSON-able data: the run ``spec`` (every option but the model's name, the
    duration, the knobs it chooses and the loop's backend and record settings; ``dsc_nonadaptive`` as ``dsc``, so
    that the frozen-theta-hat ablation runs at the adaptive law's gains) and the digest of ``robot``'s compiled model
    (loaded from ``spec.model``, before the run's step is set)."""
    s = spec.flat()
    for k in _IGNORED:
        s.pop(k)
    if s["controller"] == "dsc_nonadaptive":
        s["controller"] = "dsc"
    return {"spec": s, "model": model_digest(robot.model)}


def ship_key(ident: dict) -> str:
    return hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()[:24]


def shipped_choice(spec, robot) -> tuple[dict, str] | None:
    """The shipped record for ``spec`` on ``robot`` (as :func:`ship_ident`) and its file name (relative to the
    package's data), or None when none matches. A damaged record is refused, naming its file."""
    from fjr_mujoco.resources import shipped
    folder = shipped("examples") / DESIGNS
    if not folder.is_dir():
        return None
    key = ship_key(ship_ident(spec, robot))
    for path in sorted(folder.glob("*.json")):
        try:
            d = json.loads(path.read_text())
            hit = d["key"] == key
            if hit:
                float(d["chosen"]["link_bandwidth"]), float(d["chosen"]["bias_rate"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"{path}: a shipped design record is damaged ({exc!r}); regenerate it with "
                              "tools/ship_designs.py") from None
        if hit:
            return d, f"examples/{DESIGNS}/{path.name}"
    return None
