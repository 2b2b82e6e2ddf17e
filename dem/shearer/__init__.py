"""The shearer drum scenario (docs/design.md §4): config, drum geometry, the assembled scene.

>>> from dem.shearer import resolve, build_scene, write_scene
>>> scene = build_scene(resolve("smoke", ["drum.barrel_ratio=0.6"], loading_mode="pushing"))
>>> sorted(scene.parts)
['coal_wall', 'conveyor', 'drum', 'floor', 'ranging_arm']

The loading-mode convention (sense of rotation, vane hand) lives in
:mod:`dem.shearer.geometry`; see ``docs/loading_modes.md``.
"""
from .config import LOADING_MODES, PRESETS, ConfigError, ShearerConfig, allowed_keys, parse_set, resolve
from .geometry import angular_velocity, drum_mesh, rotation_sign, vane_hand
from .scene import Part, Scene, add_scene_to_simulation, build_scene, render_scene, rotate_about_y, write_scene
from .run import run_scenario, scenario_config

__all__ = [
    "LOADING_MODES", "PRESETS", "ConfigError", "ShearerConfig", "allowed_keys", "parse_set", "resolve",
    "angular_velocity", "drum_mesh", "rotation_sign", "vane_hand",
    "Part", "Scene", "add_scene_to_simulation", "build_scene", "render_scene", "rotate_about_y", "write_scene",
    "run_scenario", "scenario_config",
]
