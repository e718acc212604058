"""Pre-training settings: the preset resolved once, and recorded by name."""

from __future__ import annotations

from dataclasses import asdict, replace

from dgac.algorithms import default_preset, get_preset
from dgac.pretraining import PretrainSettings


def test_the_preset_is_resolved_once_and_recorded_by_name() -> None:
    settings = PretrainSettings(algo="sac")
    assert settings.preset == default_preset("sac") and settings.hyperparams == get_preset(None, "sac")
    wider = replace(settings, preset="sb3:net_arch=64x64")
    assert wider.hyperparams == get_preset("sb3:net_arch=64x64", "sac") != settings.hyperparams
    # Recorded settings (pretrained.json, bench configs) hold the preset's name, not the object.
    assert asdict(wider)["preset"] == "sb3:net_arch=64x64" and "hyperparams" not in asdict(wider)
