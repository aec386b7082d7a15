"""Watching a comparison: the side-by-side replay (Meldis, Meshcat, the replay
page) in :mod:`acrobot_drake.viz.replay`, the page's controls and traces in
:mod:`acrobot_drake.viz.page`, the cameras in :mod:`acrobot_drake.viz.camera`,
the side-view animation in :mod:`acrobot_drake.viz.animation`."""

from acrobot_drake.viz.animation import (
    ANIMATION_LAYOUTS,
    ANIMATION_SIZE_PX,
    animation_frame_count,
    check_animation_target,
    write_animation,
)
from acrobot_drake.viz.replay import (
    PUBLISH_PERIOD_S,
    REPLAY_HTML,
    SPACING_M,
    aligned_states,
    build_replay,
    build_replay_scene,
    floor_z,
    instance_name,
    legend_text,
    link_shades,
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
    "ANIMATION_LAYOUTS",
    "ANIMATION_SIZE_PX",
    "PUBLISH_PERIOD_S",
    "REPLAY_HTML",
    "SPACING_M",
    "animation_frame_count",
    "aligned_states",
    "build_replay",
    "build_replay_scene",
    "check_animation_target",
    "floor_z",
    "instance_name",
    "legend_text",
    "link_shades",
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
