"""Scenarios: everything that defines one simulated table-top episode, read from YAML.

A scenario is written in Drake's own terms where Drake has them (``directives`` are
``ModelDirective``s, ``cameras`` are ``CameraConfig``s, ``plant_config`` is a
``MultibodyPlantConfig``, ``visualization`` a ``VisualizationConfig``), beside the project's own
fields: the objects on the table, the demonstrations a person performs, and which perception
blocks to use, chosen by YAML tag (``!GNetGrasps {...}``, ``!OracleGrasps {}``, ``!DetectorGrasps {...}``)
as Drake chooses drivers.

Frames and units: the world frame W has its origin on the table top at the robot's base, +z up,
+x away from the robot across the table. Lengths in metres, angles in degrees in YAML.

(No ``from __future__ import annotations`` here: yaml_load_typed reads the field types at run time.)
"""

import dataclasses
import math
import pathlib
import typing

import cv2
import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective, PackageMap
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.sensors import CameraConfig
from pydrake.visualization import VisualizationConfig

from v2c_drake import labels
from v2c_drake.commands import CommandError, parse
from v2c_drake.devices import DEVICE_NAMES, is_device_name
from v2c_drake.errors import InputError
from v2c_drake.paths import MODELS_PACKAGE_XML, SHIPPED_WEIGHTS, resolve
from v2c_drake.video import check_video

# The table top in the world frame (metres): the robot stands at the origin near its back edge.
TABLE_X = (-0.35, 1.05)
TABLE_Y = (-0.60, 0.60)
ROBOT_CAMERA = "robot_camera"  # the camera the robot sees the table through
# The largest camera image side (pixels). A 2048 x 2048 camera's colour, depth and label images
# are 42 MB a frame, and `v2c simulate` keeps every robot camera frame (10 Hz: 2 GB for 5 s).
MAX_IMAGE_SIDE = 2048
# Gap kept between objects' footprints, and between a footprint and the table edge (metres).
PLACEMENT_CLEARANCE = 0.01


@dataclasses.dataclass
class PlacementRegion:
    """A uniformly random placement: x and y ranges (metres, world frame) and yaw (degrees)."""

    x: list[float] = dataclasses.field(default_factory=lambda: [0.35, 0.70])
    y: list[float] = dataclasses.field(default_factory=lambda: [-0.30, 0.30])
    yaw_deg: list[float] = dataclasses.field(default_factory=lambda: [-180.0, 180.0])


@dataclasses.dataclass
class ObjectConfig:
    """One object resting on the table.

    Either ``xy`` (a fixed position, metres, world frame) with ``yaw_deg``, or ``region`` (a random
    placement drawn with the scenario's seed). ``name`` is the model instance name; it defaults to
    the category, with a numeric suffix when a category appears more than once.
    """

    category: str = ""
    name: str = ""
    xy: list[float] = dataclasses.field(default_factory=list)
    yaw_deg: float = 0.0
    region: PlacementRegion | None = None


@dataclasses.dataclass
class DemonstrationConfig:
    """One demonstration by a person: the task shown, as a command sentence.

    ``video`` optionally names a recorded clip (mp4/avi) to play instead of rendering one.
    """

    command: str = ""
    video: str = ""


@dataclasses.dataclass
class OracleGrasps:
    """Grasps computed from the simulator's true object poses (no perception)."""


@dataclasses.dataclass
class GNetGrasps:
    """GNet, the learned grasp network, on the robot camera's images: ``weights`` a GNet
    checkpoint (a relative path is found from the working directory, else from the repository
    root), ``input`` "rgbd" or "rgb" (what the network was trained on), ``device`` where it runs
    (auto, cpu, cuda or cuda:N)."""

    weights: str = str(SHIPPED_WEIGHTS["gnet_rgbd"])
    input: str = "rgbd"
    device: str = "cpu"


@dataclasses.dataclass
class DetectorGrasps:
    """One of the competing grasp detectors, class-agnostic, under the oracle-localisation
    protocol (v2c_drake.detectors.localisation): ``detector`` "grconvnet", "multimodal",
    "hybrid" or "multiobject", ``weights`` its weights file (found as ``GNetGrasps.weights``
    is; empty: models/weights/<detector>.pt). Each object is located by its true mask in the
    robot camera's label image and the detector gives the grasp: Multi-Modal Grasp on the crop
    around it, the others their best-scored rectangle centred on it. ``device`` as
    ``GNetGrasps.device``. A name that is none of these is refused when the block is made
    (``blocks.make_detector_block``; `v2c run` makes it before any work)."""

    detector: str = "grconvnet"
    weights: str = ""
    device: str = "cpu"


@dataclasses.dataclass
class OracleCaption:
    """The demonstration's true command sentence (no captioning network)."""


@dataclasses.dataclass
class CNetCaption:
    """CNet, the paper's captioning network: frame features fused with the video difference map
    (``weights`` a CNet checkpoint, found as ``GNetGrasps.weights`` is; ``encoder`` the frame
    encoder the checkpoint was trained with; ``masker_weights`` the GNet-RGB whose masks cut the
    VDM views, by default the shipped one; ``device`` where the encoder and the model run, as
    ``GNetGrasps.device``)."""

    weights: str = str(SHIPPED_WEIGHTS["cnet"])
    encoder: str = str(SHIPPED_WEIGHTS["frame_encoder"])
    masker_weights: str = str(SHIPPED_WEIGHTS["gnet_rgb"])
    device: str = "cpu"


@dataclasses.dataclass
class V2CCaption:
    """The V2C baseline (Nguyen et al. 2018): frame features only (the fields as
    ``CNetCaption``'s)."""

    weights: str = str(SHIPPED_WEIGHTS["v2c"])
    encoder: str = str(SHIPPED_WEIGHTS["frame_encoder"])
    masker_weights: str = str(SHIPPED_WEIGHTS["gnet_rgb"])
    device: str = "cpu"


@dataclasses.dataclass
class PythonGrasps:
    """Your own grasp detector: ``factory`` "module:name" (imported from ``sys.path``), called
    as ``factory(**args)`` (``args``: any YAML mapping, nested mappings and lists included, as
    plain Python); it returns an object with ``input`` ("rgbd" or "rgb") and ``detect(rgb,
    depth, camera) -> list[Grasp]``. It is imported, called and its result checked when the
    diagram is built, before the simulation (v2c_drake.blocks). ``factory: gnet`` (or
    "v2c_drake.blocks:gnet") is ``!GNetGrasps`` with ``args`` as its fields (``BUILTIN_TAGS``)."""

    factory: str = ""
    args: dict[str, object] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class PythonCaption:
    """Your own captioner: ``factory`` "module:name", called as ``factory(**args)`` (as
    ``PythonGrasps``'s) when the diagram is built; it returns an object with ``caption(frames)
    -> str`` (frames: a list of HxWx3 uint8 images; see v2c_drake.blocks). ``factory: cnet`` or
    ``v2c`` is ``!CNetCaption`` or ``!V2CCaption`` with ``args`` as its fields."""

    factory: str = ""
    args: dict[str, object] = dataclasses.field(default_factory=dict)


# The built-in learned blocks' factories (``blocks.GRASP_BUILTINS``, ``blocks.CAPTION_BUILTINS``)
# and the tags they are sugar for: a scenario naming one gets the tag's block, on its device.
BUILTIN_TAGS = {"gnet": GNetGrasps, "cnet": CNetCaption, "v2c": V2CCaption}


GraspDetector = typing.Union[OracleGrasps, GNetGrasps, PythonGrasps, DetectorGrasps]
Captioner = typing.Union[OracleCaption, CNetCaption, V2CCaption, PythonCaption]


MAX_TIME_STEP = 0.01  # s; the grasp trials hold their objects up to 0.02 s and drop them at 0.05


@dataclasses.dataclass
class CalibrationBoard:
    """An ArUco grid board (OpenCV's ``cv2.aruco.GridBoard``) lying flat on the table, by which the
    demonstration camera's pose is calibrated (``v2c calibrate``): ``markers`` columns x rows of
    square markers of ``dictionary`` (a ``cv2.aruco`` predefined dictionary's name), each
    ``marker_length`` a side with ``separation`` between them and a white ``margin`` around the
    grid (metres); its centre at ``xy`` (m, world frame) on the table top, its columns along the
    world x axis turned by ``yaw_deg`` about z."""

    dictionary: str = "DICT_4X4_50"
    markers: list[int] = dataclasses.field(default_factory=lambda: [5, 4])
    marker_length: float = 0.06
    separation: float = 0.012
    margin: float = 0.02
    xy: list[float] = dataclasses.field(default_factory=lambda: [0.52, 0.0])
    yaw_deg: float = 0.0


def _default_plant_config() -> MultibodyPlantConfig:
    return MultibodyPlantConfig(time_step=0.002, discrete_contact_approximation="lagged",
                                contact_model="point")


@dataclasses.dataclass
class Scenario:
    """One episode: the station's models, the objects, cameras, demonstrations and perception.

    ``cameras`` are the station's own (``robot_camera`` is the one GNet sees through);
    ``demo_camera`` films the person's demonstration of the same table.
    """

    random_seed: int = 0
    simulation_duration: float = 5.0
    plant_config: MultibodyPlantConfig = dataclasses.field(default_factory=_default_plant_config)
    directives: list[ModelDirective] = dataclasses.field(default_factory=list)
    objects: list[ObjectConfig] = dataclasses.field(default_factory=list)
    cameras: dict[str, CameraConfig] = dataclasses.field(default_factory=dict)
    # The fixed camera that films the person's demonstrations (not part of the robot's station);
    # its X_PB is its calibration: measured, or estimated from the calibration board (v2c calibrate).
    demo_camera: CameraConfig = dataclasses.field(default_factory=CameraConfig)
    # The board the demo camera is calibrated by, where it lies when it does (None: no board).
    calibration_board: typing.Optional[CalibrationBoard] = None
    demonstrations: list[DemonstrationConfig] = dataclasses.field(default_factory=list)
    grasp_detector: GraspDetector = dataclasses.field(default_factory=OracleGrasps)
    captioner: Captioner = dataclasses.field(default_factory=OracleCaption)
    visualization: VisualizationConfig = dataclasses.field(default_factory=VisualizationConfig)
    # Held-out distribution shifts (v2c_drake.shifts) that reach the imitation: camera,
    # demo_camera, lighting, clutter, noise, speed, hand. The schema holds the names; a scenario
    # runs under them (``apps.diagrams.read_scenario``: ``shifts.shifted_scenario``).
    shifts: list[str] = dataclasses.field(default_factory=list)


@dataclasses.dataclass(frozen=True)
class ObjectPlacement:
    """An object's resolved resting pose on the table: position (m) and yaw (rad), world frame."""

    name: str
    category: str
    x: float
    y: float
    yaw: float


def package_map() -> PackageMap:
    """A PackageMap that resolves ``package://v2c_drake_models/...``."""
    packages = PackageMap()
    packages.AddPackageXml(str(MODELS_PACKAGE_XML))
    return packages


def load_scenario(path: str | pathlib.Path) -> Scenario:
    """Reads and checks a scenario file; any problem is an InputError naming file and field."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such scenario file")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file; a scenario is YAML (see scenarios/)") from None
    return load_scenario_text(text, source=str(path))


def load_scenario_text(text: str, source: str = "<string>") -> Scenario:
    """Like load_scenario, for YAML held in a string (tests, generated scenarios)."""
    if not text.strip():
        raise InputError(f"{source}: the scenario is empty; a scenario is YAML (see scenarios/)")
    try:
        data = yaml.load(text, Loader=_AnyTagLoader)  # plain data, tags kept
    except yaml.YAMLError:
        data = None  # Drake's loader says what is wrong
    block_args = _pop_block_args(data, source)
    if block_args:
        text = yaml.dump(data, Dumper=_TagDumper, sort_keys=False)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (yaml.YAMLError, RuntimeError, ValueError, TypeError, AssertionError) as error:
        # Drake's message names no field: find the one at fault
        where = _fit(data, Scenario, "") if isinstance(data, dict) else None
        message = where or " ".join(str(error).split()) or type(error).__name__
        raise InputError(f"{source}: malformed scenario: {message}") from None
    for field, args in block_args.items():
        getattr(scenario, field).args = args
    scenario.grasp_detector = _builtin_as_tag(scenario.grasp_detector, "grasp_detector", source)
    scenario.captioner = _builtin_as_tag(scenario.captioner, "captioner", source)
    check_scenario(scenario, source=source)
    return scenario


def load_board(path: str | pathlib.Path) -> CalibrationBoard:
    """A ``CalibrationBoard`` from its own YAML file (the fields of a scenario's
    ``calibration_board``), checked as a scenario's is; InputError naming the file and field."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such board file")
    try:
        text = path.read_bytes().decode("utf-8")
        data = yaml.safe_load(text)
    except (UnicodeDecodeError, yaml.YAMLError):
        raise InputError(f"{path}: not a YAML file; a board is a mapping of CalibrationBoard fields") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping of CalibrationBoard fields, got {_short(data)}")
    try:
        board = yaml_load_typed(schema=CalibrationBoard, data=text)
    except (yaml.YAMLError, RuntimeError, ValueError, TypeError) as error:
        where = _fit(data, CalibrationBoard, "") or " ".join(str(error).split())
        raise InputError(f"{path}: malformed board: {where}") from None
    _check_board(board, "board", str(path))
    return board


class _Tagged(typing.NamedTuple):
    """A YAML node with a tag (``!GNetGrasps {...}``): the tag's name and the node's value."""

    tag: str
    value: object


class _AnyTagLoader(yaml.SafeLoader):
    """Reads any scenario YAML as plain data, tags kept (``_Tagged``): for the Python blocks'
    args and for naming the field a malformed scenario gets wrong (``_fit``)."""


def _construct_tagged(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> _Tagged:
    if isinstance(node, yaml.MappingNode):
        return _Tagged(suffix, loader.construct_mapping(node, deep=True))
    if isinstance(node, yaml.SequenceNode):
        return _Tagged(suffix, loader.construct_sequence(node, deep=True))
    return _Tagged(suffix, loader.construct_scalar(node))


_AnyTagLoader.add_multi_constructor("!", _construct_tagged)


class _TagDumper(yaml.SafeDumper):
    """Writes what ``_AnyTagLoader`` read back as YAML, tags and all."""


def _represent_tagged(dumper: yaml.SafeDumper, tagged: _Tagged) -> yaml.Node:
    if isinstance(tagged.value, dict):
        return dumper.represent_mapping(f"!{tagged.tag}", tagged.value)
    if isinstance(tagged.value, list):
        return dumper.represent_sequence(f"!{tagged.tag}", tagged.value)
    return dumper.represent_scalar(f"!{tagged.tag}", tagged.value)


_TagDumper.add_representer(_Tagged, _represent_tagged)


def _pop_block_args(data, source: str) -> dict[str, dict]:
    """The ``args`` of the Python blocks in the scenario YAML ``data`` (as ``_AnyTagLoader``
    reads it), taken out of it (Drake's typed loader cannot read them: any YAML may be there),
    by field ("grasp_detector", "captioner"): plain Python (dicts, lists, scalars). InputError
    when args is not a mapping of names, or holds a YAML tag."""
    found = {}
    for field, tag in (("grasp_detector", "PythonGrasps"), ("captioner", "PythonCaption")):
        block = data.get(field) if isinstance(data, dict) else None
        if not (isinstance(block, _Tagged) and block.tag == tag and isinstance(block.value, dict)
                and "args" in block.value):
            continue
        args = block.value.pop("args")
        if args is None:
            args = {}
        if not (isinstance(args, dict) and all(isinstance(key, str) for key in args)):
            raise InputError(f"{source}: {field}.args: expected a mapping of argument names to "
                             f"values, got {_short(args)}")
        if _holds_tag(args):
            raise InputError(f"{source}: {field}.args: holds a YAML tag (!...); args are plain "
                             f"YAML: mappings, lists and scalars")
        found[field] = args
    return found


def _holds_tag(value) -> bool:
    if isinstance(value, _Tagged):
        return True
    if isinstance(value, dict):
        return any(_holds_tag(v) for v in value.values())
    if isinstance(value, list):
        return any(_holds_tag(v) for v in value)
    return False


def _builtin_as_tag(config, field: str, source: str):
    """``config``, or, for a Python block whose factory is a built-in learned block
    (``BUILTIN_TAGS``: "gnet" or "v2c_drake.blocks:gnet", ...), the tag it is sugar for with
    ``args`` as its fields: InputError for an argument that is not one of them."""
    if not isinstance(config, (PythonGrasps, PythonCaption)):
        return config
    name = config.factory.removeprefix("v2c_drake.blocks:")
    tag = BUILTIN_TAGS.get(name)
    if tag is None or (tag is GNetGrasps) != isinstance(config, PythonGrasps):
        return config
    fields = [f.name for f in dataclasses.fields(tag)]
    for key, value in config.args.items():
        if key not in fields:
            raise InputError(f"{source}: {field}.args.{key}: the built-in {name!r} is !{tag.__name__}, "
                             f"whose fields are {', '.join(fields)}")
        if not isinstance(value, str):
            raise InputError(f"{source}: {field}.args.{key}: expected a string, got {_short(value)}")
    return tag(**config.args)


def _fields(schema) -> dict | None:
    """Field name -> type of a dataclass or of a Drake config struct (``__fields__``)."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    if isinstance(getattr(schema, "__fields__", None), tuple):
        return {f.name: f.type for f in schema.__fields__}
    return None


def _fit(value, schema, path: str) -> str | None:
    """The first place below ``path`` where parsed YAML ``value`` cannot be read as ``schema``."""
    if isinstance(value, _Tagged):
        variants = typing.get_args(schema) if typing.get_origin(schema) is typing.Union else (schema,)
        named = [v for v in variants if getattr(v, "__name__", None) == value.tag]
        return _fit(value.value, named[0], path) if named else None
    origin, args = typing.get_origin(schema), typing.get_args(schema)
    if origin is typing.Union:
        if value is None and type(None) in args:
            return None
        if np.ndarray in args and isinstance(value, list):  # a vector given as a list
            return _fit(value, list[float], path)
        return _fit(value, args[0], path)  # an untagged value is read as the first variant
    if origin is list:
        if not isinstance(value, list):
            return f"{path}: expected a list, got {_short(value)}"
        return next((problem for i, item in enumerate(value)
                     if (problem := _fit(item, args[0], f"{path}[{i}]"))), None)
    if origin is dict:
        if not isinstance(value, dict):
            return f"{path}: expected a mapping of names to values, got {_short(value)}"
        return next((problem for key, item in value.items()
                     if (problem := _fit(item, args[1], f"{path}.{key}"))), None)
    fields = _fields(schema)
    if fields is not None:
        if not isinstance(value, dict):
            return f"{path or 'the scenario'}: expected a mapping of {schema.__name__} fields, got {_short(value)}"
        return next((problem for key, item in value.items() if key in fields
                     if (problem := _fit(item, fields[key], f"{path}.{key}".lstrip(".")))), None)
    if schema is float and not _reads_as(value, float):
        return f"{path}: expected a number, got {_short(value)}"
    if schema is int and not _reads_as(value, int):
        return f"{path}: expected a whole number, got {_short(value)}"
    if schema is bool and not isinstance(value, bool):
        return f"{path}: expected true or false, got {_short(value)}"
    if schema is str and isinstance(value, (list, dict)):
        return f"{path}: expected a string, got {_short(value)}"
    return None


def _short(value) -> str:
    return " ".join(repr(value).split())[:60]


def _reads_as(value, kind: type) -> bool:
    """``value`` (a YAML scalar) is one Drake reads as ``kind`` (int or float)."""
    if isinstance(value, bool) or isinstance(value, (list, dict)) or value is None:
        return False
    if isinstance(value, (int, float)):
        return kind is float or isinstance(value, int)
    try:
        kind(str(value))
    except ValueError:
        return False
    return True


def check_scenario(scenario: Scenario, source: str) -> None:
    """Raises InputError, naming the field (``objects[2].xy[0]``), for content that parses but
    cannot be built or run: checked whole, before anything is built."""
    _check_finite(scenario, "", source)
    if scenario.random_seed < 0:
        raise InputError(f"{source}: random_seed: must be >= 0, got {scenario.random_seed}")
    if not scenario.simulation_duration > 0:
        raise InputError(f"{source}: simulation_duration: must be > 0 seconds, "
                         f"got {scenario.simulation_duration}")
    if not 0 < scenario.plant_config.time_step <= MAX_TIME_STEP:
        raise InputError(f"{source}: plant_config.time_step: must be > 0 seconds (the station's "
                         f"PD actuators need a discrete plant) and at most {MAX_TIME_STEP} (coarser "
                         f"steps lose the grasped object), got {scenario.plant_config.time_step}")
    if ROBOT_CAMERA not in scenario.cameras:
        raise InputError(f"{source}: cameras.{ROBOT_CAMERA}: missing; the robot sees the table "
                         f"through it (see scenarios/stack_blocks.yaml)")
    for name, camera in scenario.cameras.items():
        _check_camera(camera, f"cameras.{name}", source)
    _check_camera(scenario.demo_camera, "demo_camera", source)
    if scenario.calibration_board is not None:
        _check_board(scenario.calibration_board, "calibration_board", source)
    _check_model_files(scenario.directives, source)
    for i, obj in enumerate(scenario.objects):
        field = f"objects[{i}]"
        if obj.category not in labels.CATEGORY_NAMES:
            raise InputError(f"{source}: {field}.category: unknown category {obj.category!r}; "
                             f"allowed: {', '.join(labels.CATEGORY_NAMES)}")
        if obj.region is None and len(obj.xy) != 2:
            raise InputError(f"{source}: {field}: give either xy: [x, y] (metres) or a region")
        if obj.region is not None and obj.xy:
            raise InputError(f"{source}: {field}: give xy or region, not both")
        if obj.region is not None:
            for axis in ("x", "y", "yaw_deg"):
                bounds = getattr(obj.region, axis)
                if len(bounds) != 2 or bounds[0] > bounds[1]:
                    raise InputError(f"{source}: {field}.region.{axis}: expected [min, max], "
                                     f"got {bounds}")
    names = [name for name, _ in _instance_names(scenario)]
    for i, name in enumerate(names):
        if names.count(name) > 1:
            raise InputError(f"{source}: objects[{i}].name: {name!r} is used twice; names must be unique")
    for i, demo in enumerate(scenario.demonstrations):
        try:
            parse(demo.command)
        except CommandError as error:
            raise InputError(f"{source}: demonstrations[{i}].command: {error}") from None
        if demo.video:
            video = resolve(demo.video)
            if not video.is_file():
                raise InputError(f"{source}: demonstrations[{i}].video: no such file {demo.video!r}")
            try:
                check_video(video)
            except InputError as error:
                raise InputError(f"{source}: demonstrations[{i}].video: {error}") from None
    if isinstance(scenario.grasp_detector, GNetGrasps) and scenario.grasp_detector.input not in ("rgbd", "rgb"):
        raise InputError(f"{source}: grasp_detector.input: {scenario.grasp_detector.input!r}; "
                         f"allowed: rgbd, rgb")
    for field in ("grasp_detector", "captioner"):
        device = getattr(getattr(scenario, field), "device", "cpu")
        if not is_device_name(device):
            raise InputError(f"{source}: {field}.device: {device!r}; allowed: {DEVICE_NAMES}")
    # Fixed placements must fit on the table and not overlap; random ones are drawn to fit.
    resolve_placements(scenario, source=source)


def _check_finite(value, path: str, source: str) -> None:
    """Every number in ``value`` (a dataclass, a Drake config struct, a list, dict or array),
    walked field by field, is finite; the first that is not is an InputError naming its path."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return
    if isinstance(value, (int, float, np.ndarray)):
        if not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise InputError(f"{source}: {path}: must be a finite number, got {value}")
        return
    if isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _check_finite(item, f"{path}[{i}]", source)
        return
    if isinstance(value, dict):
        for key, item in value.items():
            _check_finite(item, f"{path}.{key}" if path else str(key), source)
        return
    names = ([f.name for f in dataclasses.fields(value)] if dataclasses.is_dataclass(value)
             else [f.name for f in getattr(type(value), "__fields__", ())])
    for name in names:
        _check_finite(getattr(value, name), f"{path}.{name}" if path else name, source)


def _check_board(board: CalibrationBoard, field: str, source: str) -> None:
    """InputError naming ``field`` for a board OpenCV cannot make or the table cannot hold."""
    if not (board.dictionary.startswith("DICT_") and hasattr(cv2.aruco, board.dictionary)):
        names = ", ".join(n for n in dir(cv2.aruco) if n.startswith("DICT_4X4") or n.startswith("DICT_APRILTAG"))
        raise InputError(f"{source}: {field}.dictionary: {board.dictionary!r} is not a cv2.aruco dictionary; "
                         f"for example {names}")
    if len(board.markers) != 2 or min(board.markers) < 1:
        raise InputError(f"{source}: {field}.markers: expected [columns, rows], each >= 1, got {board.markers}")
    size = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary)).bytesList.shape[0]
    if board.markers[0] * board.markers[1] > size:
        raise InputError(f"{source}: {field}.markers: {board.markers[0]} x {board.markers[1]} markers, but "
                         f"{board.dictionary} has {size}")
    for name in ("marker_length", "separation", "margin"):
        if not getattr(board, name) > (0 if name == "marker_length" else -1e-12):
            raise InputError(f"{source}: {field}.{name}: must be {'> 0' if name == 'marker_length' else '>= 0'} "
                             f"metres, got {getattr(board, name)}")
    if len(board.xy) != 2:
        raise InputError(f"{source}: {field}.xy: expected [x, y] in metres, got {board.xy}")
    half = math.hypot(*board_size(board)) / 2
    if not footprint_fits_table(board.xy[0], board.xy[1], half):
        raise InputError(f"{source}: {field}.xy: the board, {half * 2:.2f} m across, does not lie on the table "
                         f"there (x {TABLE_X[0]}..{TABLE_X[1]}, y {TABLE_Y[0]}..{TABLE_Y[1]} m)")


def board_size(board: CalibrationBoard) -> tuple[float, float]:
    """The board's width (along its columns) and height (m), its margin included."""
    columns, rows = board.markers
    width = columns * board.marker_length + (columns - 1) * board.separation
    height = rows * board.marker_length + (rows - 1) * board.separation
    return width + 2 * board.margin, height + 2 * board.margin


def _check_camera(camera: CameraConfig, field: str, source: str) -> None:
    """Image sizes, rate and clipping ranges a RgbdSensor can render, in memory this machine has."""
    for side in ("width", "height"):
        size = getattr(camera, side)
        if not 0 < size <= MAX_IMAGE_SIDE:
            raise InputError(f"{source}: {field}.{side}: must be 1 to {MAX_IMAGE_SIDE} pixels, "
                             f"got {size}")
    if not camera.fps > 0:
        raise InputError(f"{source}: {field}.fps: must be > 0, got {camera.fps}")
    for near, far in (("clipping_near", "clipping_far"), ("z_near", "z_far")):
        lo, hi = getattr(camera, near), getattr(camera, far)
        if not 0 < lo < hi:
            raise InputError(f"{source}: {field}.{near}, {far}: need 0 < {near} < {far}, "
                             f"got {lo}, {hi}")
    focal = camera.focal
    for axis in ("x", "y"):
        value = getattr(focal, axis)
        if value is None:
            continue
        if isinstance(focal, CameraConfig.FovDegrees) and not 0 < value < 180:
            raise InputError(f"{source}: {field}.focal.{axis}: a field of view in (0, 180) "
                             f"degrees, got {value}")
        if isinstance(focal, CameraConfig.FocalLength) and not value > 0:
            raise InputError(f"{source}: {field}.focal.{axis}: must be > 0 pixels, got {value}")


def _check_model_files(directives: list[ModelDirective], source: str) -> None:
    packages = package_map()
    for i, directive in enumerate(directives):
        for kind in ("add_model", "add_directives"):
            item = getattr(directive, kind)
            if item is None:
                continue
            url = item.file
            if url.startswith("package://drake_models/"):
                raise InputError(f"{source}: directives[{i}].{kind}.file: {url!r} is downloaded at run "
                                 f"time; use package://v2c_drake_models/...")
            if not url.startswith("package://"):
                raise InputError(f"{source}: directives[{i}].{kind}.file: {url!r} is outside the "
                                 f"model packages; use package://v2c_drake_models/...")
            package, _, relative = url[len("package://"):].partition("/")
            if not packages.Contains(package):
                raise InputError(f"{source}: directives[{i}].{kind}.file: unknown package "
                                 f"{package!r}; allowed: v2c_drake_models")
            root = pathlib.Path(packages.GetPath(package)).resolve()
            file = (root / relative).resolve()  # `..`, a symlink or an absolute part, followed
            if not file.is_relative_to(root):
                raise InputError(f"{source}: directives[{i}].{kind}.file: {url!r} leads outside the "
                                 f"package {package!r} (to {file}); give a file inside it")
            if not file.is_file():
                raise InputError(f"{source}: directives[{i}].{kind}.file: model file {url!r} not found")


def _instance_names(scenario: Scenario) -> list[tuple[str, ObjectConfig]]:
    counts = {}
    for obj in scenario.objects:
        counts[obj.category] = counts.get(obj.category, 0) + 1
    seen: dict[str, int] = {}
    named = []
    for obj in scenario.objects:
        if obj.name:
            named.append((obj.name, obj))
            continue
        seen[obj.category] = seen.get(obj.category, 0) + 1
        suffix = f"_{seen[obj.category]}" if counts[obj.category] > 1 else ""
        named.append((obj.category + suffix, obj))
    return named


def footprint_fits_table(x: float, y: float, radius: float) -> bool:
    """Whether a circle of ``radius`` at (x, y) lies on the table top with clearance."""
    margin = radius + PLACEMENT_CLEARANCE
    return (TABLE_X[0] + margin <= x <= TABLE_X[1] - margin
            and TABLE_Y[0] + margin <= y <= TABLE_Y[1] - margin)


def resolve_placements(scenario: Scenario, source: str = "<scenario>",
                       max_tries: int = 500) -> list[ObjectPlacement]:
    """Every object's resting pose: fixed ones as given, random ones drawn with ``random_seed``.

    Fixed placements are checked first (on the table, no overlap); random placements are then
    drawn in file order by rejection sampling. The same seed always gives the same placements.
    """
    rng = np.random.default_rng(scenario.random_seed)
    placed: list[tuple[ObjectPlacement, float]] = []
    named = _instance_names(scenario)
    order = [i for i, (_, o) in enumerate(named) if o.region is None] + \
            [i for i, (_, o) in enumerate(named) if o.region is not None]
    result: dict[int, ObjectPlacement] = {}

    def overlaps(x: float, y: float, radius: float) -> str | None:
        for other, other_radius in placed:
            if math.hypot(x - other.x, y - other.y) < radius + other_radius + PLACEMENT_CLEARANCE:
                return other.name
        return None

    for i in order:
        name, obj = named[i]
        radius = labels.category(obj.category).footprint_radius
        if obj.region is None:
            x, y = obj.xy
            yaw = math.radians(obj.yaw_deg)
            if not footprint_fits_table(x, y, radius):
                raise InputError(
                    f"{source}: objects[{i}].xy: {name} at ({x:.3f}, {y:.3f}) is off the table; "
                    f"allowed x in [{TABLE_X[0] + radius:.2f}, {TABLE_X[1] - radius:.2f}], "
                    f"y in [{TABLE_Y[0] + radius:.2f}, {TABLE_Y[1] - radius:.2f}] m")
            other = overlaps(x, y, radius)
            if other is not None:
                raise InputError(f"{source}: objects[{i}].xy: {name} at ({x:.3f}, {y:.3f}) overlaps "
                                 f"{other}; footprints must be {PLACEMENT_CLEARANCE} m apart")
        else:
            region = obj.region
            for _ in range(max_tries):
                x = rng.uniform(*region.x)
                y = rng.uniform(*region.y)
                yaw = math.radians(rng.uniform(*region.yaw_deg))
                if footprint_fits_table(x, y, radius) and overlaps(x, y, radius) is None:
                    break
            else:
                raise InputError(f"{source}: objects[{i}].region: found no free place on the table "
                                 f"for {name} in {max_tries} tries; widen the region or remove objects")
        placement = ObjectPlacement(name, obj.category, float(x), float(y), float(yaw))
        placed.append((placement, radius))
        result[i] = placement
    return [result[i] for i in range(len(named))]


def on_device(config, device: str):
    """A perception block's config (``GraspDetector``, ``Captioner``) with its networks on
    ``device``; a block without networks (the oracles, your own) as it is."""
    return dataclasses.replace(config, device=device) if hasattr(config, "device") else config


def with_device(scenario: Scenario, device: str) -> Scenario:
    """``scenario`` with the networks of its grasp detector and captioner on ``device``."""
    return dataclasses.replace(scenario, grasp_detector=on_device(scenario.grasp_detector, device),
                               captioner=on_device(scenario.captioner, device))
