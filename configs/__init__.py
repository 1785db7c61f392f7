"""Configuration presets shipped with pipetopo (the YAML files beside this one)."""
