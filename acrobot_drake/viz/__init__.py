"""Watching a comparison: the side-by-side replay (Meldis, Meshcat, the replay
page) in :mod:`acrobot_drake.viz.replay`, the side-view animation in
:mod:`acrobot_drake.viz.animation`."""

from acrobot_drake.viz.animation import animation_frame_count, check_animation_target, write_animation
from acrobot_drake.viz.replay import (
    PUBLISH_PERIOD_S,
    REPLAY_HTML,
    SPACING_M,
    build_replay,
    build_replay_scene,
    instance_name,
    legend_text,
    meldis_camera_file,
    offset_y,
    play,
    replay_html,
    replay_states,
    show_in_meldis,
    show_in_meshcat,
    upright_height,
)

__all__ = [
    "PUBLISH_PERIOD_S",
    "REPLAY_HTML",
    "SPACING_M",
    "animation_frame_count",
    "build_replay",
    "build_replay_scene",
    "check_animation_target",
    "instance_name",
    "legend_text",
    "meldis_camera_file",
    "offset_y",
    "play",
    "replay_html",
    "replay_states",
    "show_in_meldis",
    "show_in_meshcat",
    "upright_height",
    "write_animation",
]
