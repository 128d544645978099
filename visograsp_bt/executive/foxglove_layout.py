"""The Foxglove layout for ``run.mcap`` and the live view, built with ``foxglove.layouts``, shipped as JSON.

``foxglove_layout.json`` next to this module is the output of :func:`layout_json`; a test keeps the two
in sync. Regenerate with ``python -m visograsp_bt.executive.foxglove_layout``.

Panels (docs/recording.md says how each helps): the wrist colour image with O' boxes drawn on it
(image annotations) and the depth image; the 3D scene (robot model on TF, cloud, O' boxes, grasps
coloured by quality, V-NBV field, camera path; the simulation's true boxes listed but hidden); the tree
state, the log and the VLM exchange; q* against q_max and kappa* against kappa_max; the gripper's width
and force; the root status and the gripper's object signal over time.
"""

from __future__ import annotations

from pathlib import Path

import foxglove.layouts as fl

from visograsp_bt.executive.foxglove_convert import WORLD_FRAME

LAYOUT_FILE = Path(__file__).with_name("foxglove_layout.json")

THREE_D_TOPICS = ("/robot/model", "/objects", "/grasps", "/vnbv/field", "/vnbv/camera_path")
"""SceneUpdate topics shown in 3D (besides the cloud)."""

HIDDEN_THREE_D_TOPICS = ("/sim/objects",)
"""Listed in the 3D panel but off: the simulation's ground truth, to be switched on deliberately."""


def _images() -> fl.SplitContainer:
    color = fl.ImagePanel(
        title="Wrist camera (O' boxes drawn)",
        config=fl.ImageConfig(
            image_mode=fl.ImageModeConfig(
                image_topic="/camera/color",
                calibration_topic="/camera/calibration",
                annotations={"/camera/annotations": fl.ImageAnnotationSettings(visible=True)},
            )
        ),
    )
    depth = fl.ImagePanel(
        title="Depth", config=fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic="/camera/depth"))
    )
    return fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(proportion=1, content=color), fl.SplitItem(proportion=1, content=depth)],
    )


def _scene() -> fl.ThreeDeePanel:
    topics: dict[str, fl.BaseRendererTopicSettings] = {
        "/camera/points": fl.BaseRendererPointCloudTopicSettings(visible=True, point_size=3.0)
    }
    topics |= {topic: fl.BaseRendererSceneUpdateTopicSettings(visible=True) for topic in THREE_D_TOPICS}
    topics |= {
        topic: fl.BaseRendererSceneUpdateTopicSettings(visible=False) for topic in HIDDEN_THREE_D_TOPICS
    }
    return fl.ThreeDeePanel(
        title="Scene: robot, O', grasps, V-NBV",
        config=fl.ThreeDeeConfig(
            follow_tf=WORLD_FRAME,
            fixed_frame=WORLD_FRAME,
            topics=topics,
        ),
    )


def _plots() -> list[fl.SplitItem]:
    criteria = fl.PlotPanel(
        title="Best grasp: q* vs q_max, kappa* vs kappa_max",
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value="/grasps/stats.best_q", label="q*"),
                fl.PlotSeries(value="/grasps/stats.q_max", label="q_max", line_style="dashed"),
                fl.PlotSeries(value="/grasps/stats.best_kappa", label="kappa*", use_right_y_axis=True),
                fl.PlotSeries(
                    value="/grasps/stats.kappa_max",
                    label="kappa_max",
                    use_right_y_axis=True,
                    line_style="dashed",
                ),
            ],
            show_legend=True,
        ),
    )
    gripper = fl.PlotPanel(
        title="Gripper: width and force",
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value="/robot/gripper.width_m", label="width (m)"),
                fl.PlotSeries(value="/robot/gripper.force_n", label="force (N)", use_right_y_axis=True),
            ],
            show_legend=True,
        ),
    )
    status = fl.StateTransitionsPanel(
        title="Root status, object signal",
        config=fl.StateTransitionsConfig(
            paths=[
                fl.StateTransitionsSeries(value="/tree/state.status", label="root"),
                fl.StateTransitionsSeries(value="/robot/gripper.held", label="held"),
            ]
        ),
    )
    return [
        fl.SplitItem(proportion=1, content=criteria),
        fl.SplitItem(proportion=1, content=gripper),
        fl.SplitItem(proportion=1, content=status),
    ]


def build_layout() -> fl.Layout:
    """The layout object."""
    tabs = fl.TabContainer(
        tabs=[
            fl.TabItem(
                title="Tree",
                content=fl.RawMessagesPanel(
                    title="Tree state", config=fl.RawMessagesConfig(topic_path="/tree/state")
                ),
            ),
            fl.TabItem(
                title="Log", content=fl.LogPanel(title="Log", config=fl.LogConfig(topic_to_render="/log"))
            ),
            fl.TabItem(
                title="VLM",
                content=fl.RawMessagesPanel(
                    title="VLM questions and answers",
                    config=fl.RawMessagesConfig(topic_path="/vlm", expansion="all"),
                ),
            ),
        ]
    )
    right = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=2, content=tabs), *_plots()])
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=1, content=_images()),
                fl.SplitItem(proportion=2, content=_scene()),
                fl.SplitItem(proportion=1, content=right),
            ],
        )
    )


def layout_json() -> str:
    """The layout as the JSON text shipped in :data:`LAYOUT_FILE`."""
    return build_layout().to_json() + "\n"


if __name__ == "__main__":
    LAYOUT_FILE.write_text(layout_json(), encoding="utf-8")
    print(f"wrote {LAYOUT_FILE}")
