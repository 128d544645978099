"""The Foxglove layout for ``run.mcap``, built with ``foxglove.layouts`` and shipped as JSON.

``foxglove_layout.json`` next to this module is the output of :func:`layout_json`; a test keeps the two
in sync. Regenerate with ``python -m visograsp_bt.executive.foxglove_layout``.

Panels: wrist colour image (with calibration), depth image, the 3D scene (cloud, objects, grasps,
V-NBV field, camera path, TF), the tree state (raw JSON), a plot of the best grasp's q and κ, the
tree's root status over time, and the VLM's questions and answers.
"""

from __future__ import annotations

from pathlib import Path

import foxglove.layouts as fl

from visograsp_bt.executive.foxglove_convert import WORLD_FRAME

LAYOUT_FILE = Path(__file__).with_name("foxglove_layout.json")

THREE_D_TOPICS = ("/camera/points", "/objects", "/grasps", "/vnbv/field", "/vnbv/camera_path")


def build_layout() -> fl.Layout:
    """The layout object."""
    color = fl.ImagePanel(
        title="Wrist camera",
        config=fl.ImageConfig(
            image_mode=fl.ImageModeConfig(
                image_topic="/camera/color", calibration_topic="/camera/calibration"
            )
        ),
    )
    depth = fl.ImagePanel(
        title="Depth", config=fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic="/camera/depth"))
    )
    topics: dict[str, fl.BaseRendererTopicSettings] = {
        THREE_D_TOPICS[0]: fl.BaseRendererPointCloudTopicSettings(visible=True, point_size=3.0)
    }
    topics |= {topic: fl.BaseRendererSceneUpdateTopicSettings(visible=True) for topic in THREE_D_TOPICS[1:]}
    scene = fl.ThreeDeePanel(
        title="Scene",
        config=fl.ThreeDeeConfig(follow_tf=WORLD_FRAME, fixed_frame=WORLD_FRAME, topics=topics),
    )
    tree_state = fl.RawMessagesPanel(
        title="Tree state", config=fl.RawMessagesConfig(topic_path="/tree/state")
    )
    vlm = fl.RawMessagesPanel(
        title="VLM questions and answers", config=fl.RawMessagesConfig(topic_path="/vlm", expansion="all")
    )
    plot = fl.PlotPanel(
        title="Best grasp: q and kappa",
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value="/grasps/stats.best_q", label="q*"),
                fl.PlotSeries(value="/grasps/stats.best_kappa", label="kappa*", use_right_y_axis=True),
            ],
            show_legend=True,
        ),
    )
    status = fl.StateTransitionsPanel(
        title="Root status",
        config=fl.StateTransitionsConfig(
            paths=[fl.StateTransitionsSeries(value="/tree/state.status", label="root")]
        ),
    )
    left = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(proportion=1, content=color),
            fl.SplitItem(proportion=1, content=depth),
        ],
    )
    right = fl.SplitContainer(
        direction="column",
        items=[
            fl.SplitItem(
                proportion=2,
                content=fl.TabContainer(
                    tabs=[
                        fl.TabItem(title="Tree", content=tree_state),
                        fl.TabItem(title="VLM", content=vlm),
                    ]
                ),
            ),
            fl.SplitItem(proportion=1, content=plot),
            fl.SplitItem(proportion=1, content=status),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=1, content=left),
                fl.SplitItem(proportion=2, content=scene),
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
