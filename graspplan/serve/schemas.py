"""The request and response bodies of ``graspplan serve`` (pydantic v2; they make /openapi.json).

Requests are strict about their keys (an unknown key is a 422 naming it) and reject NaN / inf;
the shapes and ranges of poses, configurations and names are checked by graspplan's own
validators (``check_target``, ``Robot.check_q``, the menu's cluster lookup) inside the engine, so
the messages are the command line's. Responses are the CLI's ``--json`` objects; they may gain
keys in later versions (``extra="allow"``). Units SI, quaternions **w x y z**.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from graspplan.engine import MAX_PREGRASP_OFFSET, MAX_SEED, PREGRASP_OFFSET
from graspplan.scene import MAX_SHAPES

__all__ = [
    "MAX_CANDIDATES", "MAX_SAMPLES", "MAX_POSES", "MAX_OBSTACLES", "MAX_RATE",
    "Pose", "SampleRequest", "ClassifyRequest", "SelectRequest", "ReachRequest", "Obstacle",
    "SceneRequest", "ErrorResponse", "HealthResponse", "ObjectsResponse", "ClustersResponse",
    "SampleResponse", "ClassifyResponse", "SelectResponse", "ReachResponse", "SceneResponse",
]

#: Grasp poses one /select may sample (the CLI allows 10 000: a service keeps a request from
#: holding a worker for minutes).
MAX_CANDIDATES = 512
#: Poses one /sample may draw.
MAX_SAMPLES = 10_000
#: Poses one /classify may score.
MAX_POSES = 10_000
#: Obstacles one /scene may hold (a scene file's bound, :data:`graspplan.scene.MAX_SHAPES`).
MAX_OBSTACLES = MAX_SHAPES
#: [Hz] the highest control rate one /reach may simulate (ticks = rate × duration; the CLI
#: allows 10 kHz).
MAX_RATE = 2_000.0

#: A pose: 7 numbers ``[x, y, z, qw, qx, qy, qz]`` (m, unit wxyz quaternion), or the CLI's
#: string ``"x y z qw qx qy qz"``.
Pose = list[float] | str


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class _Response(BaseModel):
    model_config = ConfigDict(extra="allow")


# --------------------------------------------------------------------------------- requests
class SampleRequest(_Request):
    """Grasp poses drawn from an object's clusters (by weight)."""

    object: str | None = Field(None, description="object on the menu (may be omitted when the "
                                                 "menu holds one)")
    n: int = Field(10, ge=1, le=MAX_SAMPLES, description="poses to draw")
    clusters: list[str] | str | None = Field(None, description="clusters to draw from "
                                                               "(default: all, by weight)")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of numpy.random.default_rng")
    object_pose: Pose | None = Field(None, description="when given, the poses are expressed in "
                                                       "the world for this object pose")


class ClassifyRequest(_Request):
    """Which grasp each observed hand pose is (or ``"none"``)."""

    object: str | None = None
    poses: list[list[float]] = Field(..., min_length=1, max_length=MAX_POSES,
                                     description="hand poses, each [x y z qw qx qy qz], in the "
                                                 "object frame (or the world with object_pose)")
    object_pose: Pose | None = Field(None, description="when given, ``poses`` are world poses")


class SelectRequest(_Request):
    """Ranked reachable grasps (``graspplan select … --json``)."""

    object: str | None = None
    robot: str | None = Field(None, description="one of the server's robots (default: its first)")
    object_pose: Pose = Field(..., description="the object frame in the world")
    base: Pose | None = Field(None, description="the robot base in the world (default: origin)")
    table: float | None = Field(None, description="[m] table-top height the gripper must stay "
                                                  "above (default: the scene's)")
    scene: bool = Field(True, description="use the server's scene (POST /scene)")
    clusters: list[str] | str | None = None
    candidates: int = Field(32, ge=1, le=MAX_CANDIDATES, description="grasp poses sampled")
    n: int = Field(5, ge=1, description="candidates returned (the CLI's -n/--top)")
    clearance: bool = Field(True, description="compute the clearance of the n returned "
                                              "candidates, as the CLI does (the smallest "
                                              "link-environment distance along the pre-grasp, "
                                              "approach and grasp, on the links' meshes [m]; "
                                              "~10 % of a selection's time); false: their "
                                              "clearance is null")
    pregrasp_offset: float = Field(PREGRASP_OFFSET, ge=0.0, le=MAX_PREGRASP_OFFSET,
                                   description="[m] back-off along the approach axis")
    seed: int = Field(0, ge=0, le=MAX_SEED)
    q0: list[float] | None = Field(None, description="the robot's configuration now (default: "
                                                     "home); q_current: its 0.1 name")
    q_current: list[float] | None = Field(None, description="deprecated: q0",
                                          deprecated=True)


class ReachRequest(_Request):
    """A simulated reach (``graspplan reach … --json``): to ``target``, or to the best grasp of
    ``object`` at ``object_pose``.
    """

    robot: str | None = None
    target: Pose | None = Field(None, description="grasp-frame target in the world")
    object: str | None = None
    object_pose: Pose | None = None
    clusters: list[str] | str | None = None
    candidates: int = Field(32, ge=1, le=MAX_CANDIDATES)
    base: Pose | None = None
    table: float | None = None
    scene: bool = True
    q0: list[float] | None = Field(None, description="start configuration (default: home)")
    rate: float = Field(500.0, gt=0.0, le=MAX_RATE, description="[Hz] control rate")
    pregrasp_offset: float = Field(PREGRASP_OFFSET, ge=0.0, le=MAX_PREGRASP_OFFSET)
    seed: int = Field(0, ge=0, le=MAX_SEED)
    trajectory: bool = Field(False, description="include the joint trajectory (ts, qs)")


class Obstacle(_Request):
    """One obstacle, as a scene TOML's ``[[box]]`` / ``[[cylinder]]`` / … table."""

    kind: Literal["box", "cylinder", "sphere", "capsule", "mesh"]
    pose: Pose = Field(..., description="the shape's frame in the world")
    name: str | None = Field(None, max_length=200)
    size: list[float] | None = Field(None, description="box: full extents [m]")
    radius: float | None = Field(None, gt=0.0)
    length: float | None = Field(None, gt=0.0, description="cylinder / capsule, along local z")
    file: str | None = Field(None, max_length=255, description="mesh: a file NAME in the "
                                                             "server's --mesh-dir (no paths)")
    scale: float | None = Field(None, gt=0.0, description="mesh: scale factor (default 1)")


class SceneRequest(_Request):
    """Replace the server's scene obstacles (and its table height). Each obstacle is checked by
    ``graspplan.scene.Scene.from_dict`` (a scene TOML's rules, ``docs/scene-format.md``).
    """

    table: float | None = Field(None, description="[m] table-top height (none: no table)")
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=MAX_OBSTACLES)


# --------------------------------------------------------------------------------- responses
class ErrorResponse(_Response):
    """Every error's body: the message, the request field it is about (None: the whole body) and
    the request's id (as in the server's log).
    """

    error: str
    field: str | None = None
    request_id: str | None = None


class HealthResponse(_Response):
    """GET /health: the service's version, worker count and kind, and the objects and robots it
    serves.
    """

    status: Literal["ok"]
    version: str
    workers: int
    concurrency: Literal["processes", "threads"]
    objects: list[str]
    robots: list[str]


class ObjectOut(_Response):
    """One object on the menu: its model file name (never the server's path) and cluster names."""

    object: str
    model: str
    clusters: list[str]


class ObjectsResponse(_Response):
    """GET /objects: every object on the menu."""

    objects: list[ObjectOut]


class ClusterRow(_Response):
    """One cluster of a model, as ``graspplan menu --json``: mean [m] (3,), spread [m] (3,: 1-σ
    along the covariance's principal axes, largest first), orientation type and concentration.
    """

    name: str
    type: str
    weight: float
    mean: list[float]
    spread: list[float]
    concentration: float


class ClustersResponse(_Response):
    """GET /objects/NAME/clusters: the object's model file name and its clusters."""

    object: str
    file: str
    clusters: list[ClusterRow]


class SampleResponse(_Response):
    """POST /sample: the drawn poses (n, 7) in ``frame`` and each one's cluster name (n,)."""

    object: str
    frame: Literal["object", "world"]
    poses: list[list[float]]
    clusters: list[str]


class ClassifyResponse(_Response):
    """POST /classify: for n poses and the object's m clusters (``names``), the labels (n,:
    ``"none"`` outside every cluster), posterior (n, m), log_density (n,) and inside (n, m).
    """

    object: str
    names: list[str]
    labels: list[str]
    posterior: list[list[float]]
    log_density: list[float]
    inside: list[list[bool]]


class CandidateOut(_Response):
    """One ranked feasible grasp: its score (and parts), grasp and pre-grasp poses (7,) in the
    world, goal and pre-grasp configurations (nq,), clearance [m] and penetration [m].
    """

    rank: int
    cluster: str
    score: float
    score_parts: dict[str, float]
    grasp_pose: list[float]
    pregrasp_pose: list[float]
    q_goal: list[float]
    q_pregrasp: list[float]
    object_frame_pose: list[float]
    girdle_angle_deg: float | None
    clearance: float | None
    penetration: float


class SelectResponse(_Response):
    """POST /select: ``graspplan select --json``'s object (candidates best first; per cluster
    what was sampled, reachable, unreachable and rejected) and the scene version it used.
    """

    model: str
    object: str
    robot: str
    object_pose: list[float]
    base: list[float]
    candidates: list[CandidateOut]
    sampled: dict[str, int]
    reachable: dict[str, int]
    unreachable: dict[str, str]
    rejected: dict[str, dict[str, int]]
    elapsed_s: float
    scene: dict
    scene_version: int


class ReachResponse(_Response):
    """POST /reach: ``graspplan reach --json``'s object (SI units, angles in rad), the target
    (7,), its source, and with ``trajectory`` the joint path ``ts`` (n,) [s], ``qs`` (n, nq).
    """

    robot: str
    target: list[float]
    source: Literal["target", "model"]
    converged: bool
    reason: str
    position_error: float | None
    orientation_error: float | None
    duration: float | None
    ticks: int
    q_final: list[float | None]
    pose_final: list[float | None]
    approach: str
    ts: list[float | None] | None = None
    qs: list[list[float | None]] | None = None
    scene_version: int


class SceneResponse(_Response):
    """GET and POST /scene: the table height [m] (None: no table), the obstacles (meshes by file
    name) and the scene's version (one more on every accepted POST).
    """

    table: float | None
    obstacles: list[dict]
    version: int
