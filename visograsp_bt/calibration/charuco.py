"""The ChArUco board: its layout, its printable image and its detection with OpenCV 4.x's ``CharucoDetector``.

Board frame (OpenCV's): origin at the outer corner of the first chessboard square, x along the
``squares_x`` columns, y along the ``squares_y`` rows, z into the board (away from a camera that sees it).
Image points follow OpenCV's pixel convention (the centre of pixel ``(u, v)`` is at ``(u, v)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from visograsp_bt.core.transforms import Vec3
from visograsp_bt.errors import UserInputError

MIN_SQUARES = 3
"""Fewest squares along a side (fewer leave too few inner corners for a pose)."""


@dataclass(frozen=True)
class CharucoBoardSpec:
    """Layout of a ChArUco board; it must match the printed board exactly.

    Attributes:
        squares_x: chessboard squares along the board's x axis.
        squares_y: squares along y.
        square_m: side of one chessboard square (m), as measured on the print.
        marker_m: side of the ArUco markers inside the white squares (m).
        dictionary: OpenCV predefined ArUco dictionary name (``DICT_5X5_100`` ...).

    """

    squares_x: int = 7
    squares_y: int = 5
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        """Refuse layouts OpenCV cannot detect (names the field)."""
        if self.squares_x < MIN_SQUARES or self.squares_y < MIN_SQUARES:
            raise UserInputError(
                f"board: squares must be at least {MIN_SQUARES}x{MIN_SQUARES}, "
                f"got {self.squares_x}x{self.squares_y}"
            )
        if not (0.0 < self.marker_m < self.square_m):
            raise UserInputError(
                f"board: marker size must be positive and smaller than the square "
                f"({self.marker_m * 1000:g} mm vs {self.square_m * 1000:g} mm)"
            )
        if not self.dictionary.startswith("DICT_") or not hasattr(cv2.aruco, self.dictionary):
            raise UserInputError(f"board: unknown ArUco dictionary {self.dictionary!r} (e.g. DICT_5X5_100)")
        markers = (self.squares_x * self.squares_y) // 2
        if markers > _dictionary_size(self.dictionary):
            raise UserInputError(
                f"board: {self.squares_x}x{self.squares_y} squares need {markers} markers, "
                f"more than {self.dictionary} holds"
            )

    @property
    def size_m(self) -> tuple[float, float]:
        """Width (x) and height (y) of the chessboard area (m)."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    @property
    def center_board(self) -> Vec3:
        """Centre of the chessboard area in the board frame (m)."""
        w, h = self.size_m
        return np.array([w / 2.0, h / 2.0, 0.0])


def _dictionary_size(name: str) -> int:
    return int(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name)).bytesList.shape[0])


def make_board(spec: CharucoBoardSpec) -> cv2.aruco.CharucoBoard:
    """Build the OpenCV board object of ``spec``."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec.dictionary))
    return cv2.aruco.CharucoBoard((spec.squares_x, spec.squares_y), spec.square_m, spec.marker_m, dictionary)


def board_image(spec: CharucoBoardSpec, *, px_per_square: int, margin_px: int = 0) -> NDArray[np.uint8]:
    """Draw the board as a greyscale image with a white margin of ``margin_px`` (to print or texture)."""
    w = spec.squares_x * px_per_square + 2 * margin_px
    h = spec.squares_y * px_per_square + 2 * margin_px
    return np.asarray(
        make_board(spec).generateImage((w, h), marginSize=margin_px, borderBits=1), dtype=np.uint8
    )


@dataclass(frozen=True)
class CharucoDetection:
    """The board corners found in one image.

    Attributes:
        ids: chessboard corner ids (N,).
        image_points_px: their sub-pixel positions (N, 2), OpenCV pixel convention.
        object_points_board: the same corners in the board frame (N, 3) (m).
        markers: ArUco markers detected.

    """

    ids: NDArray[np.int32]
    image_points_px: NDArray[np.float64]
    object_points_board: NDArray[np.float64]
    markers: int


@dataclass(frozen=True)
class DetectorSettings:
    """Tuning of the detection.

    Attributes:
        subpix_window_px: half size of the marker corner sub-pixel refinement window (OpenCV's
            ``cornerRefinementWinSize``); ChArUco corners are refined by the detector itself.
        min_markers: markers adjacent to a chessboard corner needed to report it (1 or 2; 2 is stricter).

    """

    subpix_window_px: int = 5
    min_markers: int = 2


class CharucoBoardDetector:
    """Finds a board of known layout in colour or grey images (OpenCV ``aruco.CharucoDetector``)."""

    def __init__(self, spec: CharucoBoardSpec, *, settings: DetectorSettings | None = None) -> None:
        """Build the OpenCV detector for ``spec``."""
        settings = settings or DetectorSettings()
        self.spec = spec
        self.board = make_board(spec)
        self._corners_board = np.asarray(self.board.getChessboardCorners(), dtype=np.float64).reshape(-1, 3)
        marker_params = cv2.aruco.DetectorParameters()
        marker_params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        marker_params.cornerRefinementWinSize = settings.subpix_window_px
        charuco_params = cv2.aruco.CharucoParameters()
        charuco_params.minMarkers = settings.min_markers
        self._detector = cv2.aruco.CharucoDetector(self.board, charuco_params, marker_params)

    def detect(self, image: NDArray[np.uint8]) -> CharucoDetection | None:
        """Detect the board in an RGB (H, W, 3) or grey (H, W) image; None when no corner is found."""
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        corners, ids, _, marker_ids = self._detector.detectBoard(np.ascontiguousarray(gray))
        if ids is None or len(ids) == 0:
            return None
        corner_ids = np.asarray(ids, dtype=np.int32).reshape(-1)
        return CharucoDetection(
            ids=corner_ids,
            image_points_px=np.asarray(corners, dtype=np.float64).reshape(-1, 2),
            object_points_board=self._corners_board[corner_ids],
            markers=0 if marker_ids is None else len(marker_ids),
        )

    def corners_collinear(self, detection: CharucoDetection) -> bool:
        """Whether the detected corners lie on one line (no pose can be estimated from them)."""
        return bool(self.board.checkCharucoCornersCollinear(detection.ids.reshape(-1, 1)))
