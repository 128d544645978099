"""A printed ChArUco board on a thin plate, as a static textured PyBullet body (hand-eye calibration target).

The body frame is the board frame of :mod:`visograsp_bt.calibration.charuco` (origin at the outer corner
of the first chessboard square, x along the columns, y along the rows, z into the plate), so the printed
face is the plane z = 0 of the body. The face texture is ``board.generateImage`` with a white margin;
the plate's edges are white. TinyRenderer draws the inline mesh; PyBullet's EGL plugin does not load
inline meshes, so the board is for ``renderer="tiny"`` cameras.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pybullet as pb

from visograsp_bt.calibration.charuco import CharucoBoardSpec, board_image
from visograsp_bt.core.transforms import Mat4, to_pos_quat


@dataclass(frozen=True)
class BoardPlateSettings:
    """Look and size of the plate.

    Attributes:
        margin_squares: white margin around the squares, in squares (the outer squares need contrast).
        thickness_m: plate thickness (m).
        px_per_square: texture resolution; a few texels per rendered pixel keeps the texture from aliasing.

    """

    margin_squares: float = 0.5
    thickness_m: float = 0.004
    px_per_square: int = 200


def _plate_mesh(
    spec: CharucoBoardSpec, settings: BoardPlateSettings
) -> tuple[list[list[float]], list[int], list[list[float]], list[list[float]]]:
    """Build the printed face (textured) and four white edges of the plate, in the board frame."""
    w, h = spec.size_m
    m = settings.margin_squares * spec.square_m
    t = settings.thickness_m
    x0, x1, y0, y1 = -m, w + m, -m, h + m
    white = [0.5 * m / (w + 2 * m), 1.0 - 0.5 * m / (h + 2 * m)]  # a texel of the margin
    verts: list[list[float]] = []
    uvs: list[list[float]] = []
    normals: list[list[float]] = []
    tris: list[int] = []

    def quad(corners: list[list[float]], normal: list[float], corner_uvs: list[list[float]]) -> None:
        base = len(verts)
        verts.extend(corners)
        uvs.extend(corner_uvs)
        normals.extend([normal] * 4)
        tris.extend([base, base + 1, base + 2, base, base + 2, base + 3])

    # Texture v runs up the image; board y runs down it.
    # Counter-clockwise seen from the printed side (-z), as TinyRenderer culls back faces.
    face = [[x0, y0, 0.0], [x0, y1, 0.0], [x1, y1, 0.0], [x1, y0, 0.0]]
    quad(face, [0.0, 0.0, -1.0], [[0.0, 1.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    for (ax, ay), (bx, by), n in (
        ((x0, y0), (x1, y0), [0.0, -1.0, 0.0]),
        ((x1, y0), (x1, y1), [1.0, 0.0, 0.0]),
        ((x1, y1), (x0, y1), [0.0, 1.0, 0.0]),
        ((x0, y1), (x0, y0), [-1.0, 0.0, 0.0]),
    ):
        quad([[ax, ay, 0.0], [bx, by, 0.0], [bx, by, t], [ax, ay, t]], n, [white] * 4)
    return verts, tris, normals, uvs


def add_charuco_board(
    client_id: int, spec: CharucoBoardSpec, T_world_board: Mat4, *, settings: BoardPlateSettings | None = None
) -> int:
    """Place a static board plate whose board frame is ``T_world_board``; returns its body id."""
    settings = settings or BoardPlateSettings()
    margin_px = int(round(settings.margin_squares * settings.px_per_square))
    image = board_image(spec, px_per_square=settings.px_per_square, margin_px=margin_px)
    verts, tris, normals, uvs = _plate_mesh(spec, settings)
    visual = pb.createVisualShape(
        pb.GEOM_MESH, vertices=verts, indices=tris, normals=normals, uvs=uvs, physicsClientId=client_id
    )
    w, h = spec.size_m
    m = settings.margin_squares * spec.square_m
    collision = pb.createCollisionShape(
        pb.GEOM_BOX,
        halfExtents=[w / 2 + m, h / 2 + m, settings.thickness_m / 2],
        collisionFramePosition=[w / 2, h / 2, settings.thickness_m / 2],
        physicsClientId=client_id,
    )
    position, quat = to_pos_quat(T_world_board)
    body = pb.createMultiBody(
        0.0,
        collision,
        visual,
        basePosition=position.tolist(),
        baseOrientation=quat.tolist(),
        physicsClientId=client_id,
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "charuco.png"
        cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
        texture = pb.loadTexture(str(path), physicsClientId=client_id)
    pb.changeVisualShape(
        body, -1, textureUniqueId=texture, rgbaColor=[1.0, 1.0, 1.0, 1.0], physicsClientId=client_id
    )
    return body


def board_on_table(
    spec: CharucoBoardSpec, center_world: tuple[float, float], yaw_deg: float, *, thickness_m: float
) -> Mat4:
    """Return ``T_world_board`` of a board lying face up on the table top, centred at ``center_world``.

    Face up means the board's z axis (into the plate) points down; ``yaw_deg`` turns the board's x axis
    from world +x about world z.
    """
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    x_axis = np.array([c, s, 0.0])
    z_axis = np.array([0.0, 0.0, -1.0])
    y_axis = np.cross(z_axis, x_axis)
    R = np.column_stack([x_axis, y_axis, z_axis])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.array([center_world[0], center_world[1], thickness_m]) - R @ spec.center_board
    return T
