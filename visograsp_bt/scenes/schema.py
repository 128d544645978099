"""Scene files: the validated YAML contract for tabletop scenes (shapes, sizes, colours, poses).

A scene file names the target (the prompt) and lists the objects on the table. Positions are object
centres in the workspace frame (origin at the centre of the table top, z up); sizes are the outer
extents in the object's own frame. Bad files raise :class:`~visograsp_bt.errors.UserInputError` whose
message names the file, the object (index and label) and the field.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from visograsp_bt.errors import UserInputError
from visograsp_bt.scenes.colors import css_rgb, nearest_color_name, normalize_color_name

TABLE_SIZE_M: tuple[float, float] = (0.8, 0.8)
"""Table top extents along world x and y (m); the top lies at z = 0, centred on the origin."""

SPHERE_EXTENT_TOLERANCE_M = 1e-3
"""A sphere's three extents (and a circular cylinder's x/y) must agree within this (m)."""

Shape = Literal["cup", "bowl", "box", "cylinder", "sphere", "ellipsoid"]
Pattern = Literal["plain", "striped", "dotted", "checkered"]
StrictFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
"""A number written as a number, finite (NaN and infinity are refused with the field named)."""
Vec3Field = Annotated[list[StrictFloat], Field(min_length=3, max_length=3)]

CONTAINER_SHAPES: frozenset[str] = frozenset({"cup", "bowl"})
"""Open containers: other objects can rest inside them."""


class ObjectSpec(BaseModel):
    """One object of a scene file (see the module docstring for frames and units)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    label: Annotated[str, Field(strict=True, min_length=1)]
    shape: Shape
    size: Vec3Field
    color: (
        Annotated[str, Field(strict=True)] | Annotated[list[StrictFloat], Field(min_length=3, max_length=3)]
    )
    pattern: Pattern = "plain"
    position: Vec3Field
    rpy_deg: Vec3Field = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    mass: Annotated[float, Field(strict=True, gt=0.0, allow_inf_nan=False)] | None = None

    @field_validator("size")
    @classmethod
    def _positive_size(cls, v: list[float]) -> list[float]:
        if any(s <= 0.0 for s in v):
            raise ValueError(f"every extent must be positive (metres), got {v}")
        return v

    @field_validator("color")
    @classmethod
    def _known_color(cls, v: str | list[float]) -> str | list[float]:
        if isinstance(v, str):
            if css_rgb(v) is None:
                raise ValueError(
                    f"unknown colour name '{v}' (use a CSS colour name such as 'red' or [r, g, b])"
                )
            return normalize_color_name(v)
        if any(c < 0.0 or c > 1.0 for c in v):
            raise ValueError(f"rgb components must lie in 0..1, got {v}")
        return v

    @model_validator(mode="after")
    def _shape_extents(self) -> ObjectSpec:
        sx, sy, sz = self.size
        if self.shape == "sphere" and (
            abs(sx - sy) > SPHERE_EXTENT_TOLERANCE_M or abs(sx - sz) > SPHERE_EXTENT_TOLERANCE_M
        ):
            raise ValueError(
                f"field 'size': a sphere needs three equal extents, got {self.size} (use 'ellipsoid')"
            )
        return self

    @property
    def rgb(self) -> tuple[float, float, float]:
        """The colour as (r, g, b) in 0..1."""
        if isinstance(self.color, str):
            rgb = css_rgb(self.color)
            assert rgb is not None  # guaranteed by the validator
            return rgb
        return (float(self.color[0]), float(self.color[1]), float(self.color[2]))

    @property
    def color_name(self) -> str:
        """The colour as a name (the nearest CSS name when the file gave an RGB triple)."""
        return self.color if isinstance(self.color, str) else nearest_color_name(self.rgb)

    @property
    def is_container(self) -> bool:
        """Whether the shape is an open container (cup, bowl)."""
        return self.shape in CONTAINER_SHAPES


class Scene(BaseModel):
    """A tabletop scene: the target's label (the prompt) and the objects."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Annotated[str, Field(strict=True, min_length=1)]
    description: Annotated[str, Field(strict=True)] = ""
    target: Annotated[str, Field(strict=True, min_length=1)]
    objects: Annotated[list[ObjectSpec], Field(min_length=1)]
    drop_box_m: (
        Annotated[float, Field(strict=True, gt=0.0, le=min(TABLE_SIZE_M), allow_inf_nan=False)] | None
    ) = None
    """Optional: side of a temporary square box, centred on the origin, in which the objects settle
    before it is removed (VGN-style piles); None (default) settles without a box."""

    @model_validator(mode="after")
    def _consistent(self) -> Scene:
        seen: dict[str, int] = {}
        half_x, half_y = TABLE_SIZE_M[0] / 2.0, TABLE_SIZE_M[1] / 2.0
        for i, obj in enumerate(self.objects):
            if obj.label in seen:
                raise ValueError(
                    f"object {i} ('{obj.label}'), field 'label': duplicate label, "
                    f"already used by object {seen[obj.label]}"
                )
            seen[obj.label] = i
            x, y, z = obj.position
            if abs(x) > half_x or abs(y) > half_y or z < 0.0:
                raise ValueError(
                    f"object {i} ('{obj.label}'), field 'position': {obj.position} is off the table "
                    f"(|x| <= {half_x}, |y| <= {half_y}, z >= 0 m)"
                )
        if self.target not in seen:
            raise ValueError(
                f"field 'target': '{self.target}' is not the label of any object ({sorted(seen)})"
            )
        return self

    def object(self, label: str) -> ObjectSpec:
        """The object with this label (KeyError if none)."""
        for obj in self.objects:
            if obj.label == label:
                return obj
        raise KeyError(label)

    def with_target(self, label: str) -> Scene:
        """The same scene asking for another object."""
        return self.model_copy(update={"target": label})

    def to_yaml(self) -> str:
        """The scene as a YAML document that :func:`parse_scene` reads back to an equal scene."""
        return yaml.safe_dump(
            self.model_dump(mode="json", exclude_none=True), sort_keys=False, default_flow_style=None
        )


BUNDLED_PACKAGE = "visograsp_bt.scenes.bundled"


def bundled_scene_names() -> list[str]:
    """Names of the scenes shipped with the package (file stems), sorted."""
    root = resources.files(BUNDLED_PACKAGE)
    return sorted(p.name[: -len(".yaml")] for p in root.iterdir() if p.name.endswith(".yaml"))


def _describe_error(err: dict[str, Any], data: Any) -> str:
    loc = list(err["loc"])
    msg = str(err["msg"]).removeprefix("Value error, ")
    if not loc:
        return msg
    if loc[0] == "objects" and len(loc) >= 2 and isinstance(loc[1], int):
        index = loc[1]
        label = "?"
        objects = data.get("objects") if isinstance(data, dict) else None
        if isinstance(objects, list) and index < len(objects) and isinstance(objects[index], dict):
            label = str(objects[index].get("label", "?"))
        field = ".".join(str(p) for p in loc[2:] if not isinstance(p, int)) or "(object)"
        if err["type"] == "extra_forbidden":
            return f"object {index} ('{label}'), field '{field}': unknown field"
        if field == "(object)" and msg.startswith("field "):
            return f"object {index} ('{label}'), {msg}"
        return f"object {index} ('{label}'), field '{field}': {msg}"
    field = ".".join(str(p) for p in loc if not isinstance(p, int))
    if err["type"] == "extra_forbidden":
        return f"field '{field}': unknown field"
    return f"field '{field}': {msg}"


def parse_scene(text: str, source: str = "<string>") -> Scene:
    """Parse and validate a scene document.

    Args:
        text: YAML text.
        source: the file name to put in error messages.

    Returns:
        The validated scene.

    Raises:
        UserInputError: bad YAML or a field that violates the contract; the message names ``source``,
            the object (index and label) and the field.

    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise UserInputError(f"{source}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise UserInputError(f"{source}: a scene file must be a mapping with name, target and objects")
    try:
        return Scene.model_validate(data)
    except ValidationError as exc:
        problems = [_describe_error(dict(e), data) for e in exc.errors()]
        raise UserInputError(f"{source}: " + "; ".join(problems)) from None


def load_scene(name_or_path: str | Path) -> Scene:
    """Load a bundled scene by name or a scene file by path.

    Args:
        name_or_path: a name from :func:`bundled_scene_names` or a path to a YAML file.

    Returns:
        The validated scene.

    Raises:
        UserInputError: unknown name, unreadable file, or an invalid scene (see :func:`parse_scene`).

    """
    name = str(name_or_path)
    if name in bundled_scene_names():
        resource = resources.files(BUNDLED_PACKAGE) / f"{name}.yaml"
        return parse_scene(resource.read_text(encoding="utf-8"), source=f"{name}.yaml (bundled)")
    path = Path(name_or_path)
    if not path.is_file():
        raise UserInputError(
            f"unknown scene '{name}': neither a bundled scene ({', '.join(bundled_scene_names())}) nor a file"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserInputError(f"{path}: cannot read scene file: {exc}") from None
    return parse_scene(text, source=str(path))
