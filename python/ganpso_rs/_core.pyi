"""Type stubs of the native module ``ganpso_rs._core`` (Rust, PyO3)."""

from os import PathLike
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
BodyRef = Union[str, int]

__version__: str

class Robot:
    """A serial arm: DH table, joint limits, base/tool, link capsules and environment."""

    @staticmethod
    def preset(name: str) -> "Robot": ...
    @staticmethod
    def presets() -> list[str]: ...
    @staticmethod
    def from_urdf(
        path_or_xml: Union[str, PathLike[str]],
        *,
        base_link: Optional[str] = None,
        tip_link: Optional[str] = None,
        package_dirs: Union[None, str, PathLike[str], Sequence[Union[str, PathLike[str]]], dict[str, Union[str, PathLike[str]]]] = None,
        allowed_pairs: Optional[Sequence[tuple[str, str]]] = None,
        max_capsules: int = 3,
        acm_samples: int = 10000,
        acm_seed: int = 0,
        ground: Optional[float] = 0.0,
    ) -> "Robot":
        """A robot from a URDF (path or XML text): the chain base_link → tip_link, collision
        capsules fitted to each link's <collision> geometry."""
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def link_names(self) -> list[str]: ...
    @property
    def joint_types(self) -> list[str]: ...
    @property
    def description_hash(self) -> str: ...
    @staticmethod
    def from_dh(
        dh: ArrayLike,
        convention: str = "standard",
        joint_limits: Optional[ArrayLike] = None,
        base: Optional[ArrayLike] = None,
        tool: Optional[ArrayLike] = None,
        name: str = "custom",
        reach: Optional[float] = None,
        link_radii: Optional[Sequence[float]] = None,
    ) -> "Robot": ...
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int: ...
    @property
    def convention(self) -> str: ...
    @property
    def reach(self) -> float: ...
    @property
    def dh(self) -> FloatArray: ...
    @property
    def joint_limits(self) -> FloatArray: ...
    @property
    def base(self) -> FloatArray: ...
    @property
    def tool(self) -> FloatArray: ...
    @property
    def is_paper_arm(self) -> bool: ...
    def fk(self, q: ArrayLike) -> FloatArray: ...
    def position(self, q: ArrayLike) -> FloatArray: ...
    def jacobian(self, q: ArrayLike) -> FloatArray: ...
    def analytic_ik(self, x: ArrayLike) -> FloatArray: ...
    def ur_ik(self, pose: ArrayLike) -> FloatArray: ...
    def joint_velocities(self, q: ArrayLike, xdot: ArrayLike) -> FloatArray: ...
    def frames(self, q: ArrayLike) -> FloatArray:
        """Every joint frame: (N, dof) -> (N, dof + 1, 4, 4), base first, tool not applied."""
    def capsules(self, q: ArrayLike) -> dict[str, Any]:
        """World-space capsules: ``a``, ``b`` (N, S, 3), ``radius`` (S,), ``body`` (S names)."""
    def in_collision(self, q: ArrayLike) -> Union[BoolArray, bool]: ...
    def clearance(self, q: ArrayLike) -> Union[FloatArray, float]: ...
    def closest_pair(self, q: ArrayLike) -> tuple[float, str, str]: ...
    def check_limits(self, q: ArrayLike) -> None: ...
    @property
    def bodies(self) -> list[str]: ...
    @property
    def body_radii(self) -> list[float]: ...
    def checked_pairs(self) -> list[tuple[str, str]]: ...
    def set_radius(self, body: BodyRef, radius: float) -> None: ...
    def allow_collision(self, a: BodyRef, b: BodyRef) -> None: ...
    def forbid_collision(self, a: BodyRef, b: BodyRef) -> None: ...
    def set_ground(self, z: Optional[float] = 0.0) -> None: ...
    @property
    def ground(self) -> Optional[float]: ...
    def add_sphere(self, center: ArrayLike, radius: float, name: Optional[str] = None) -> int: ...
    def add_box(
        self, center: ArrayLike, half_extents: ArrayLike, rotation: Optional[ArrayLike] = None, name: Optional[str] = None
    ) -> int: ...
    def add_capsule(self, a: ArrayLike, b: ArrayLike, radius: float, name: Optional[str] = None) -> int: ...
    def clear_obstacles(self) -> None: ...
    @property
    def obstacles(self) -> list[str]: ...

class Dataset:
    """Joint configurations ``q`` (N, dof), end-effector positions ``x`` (N, 3) and full
    poses ``pose`` (N, 4, 4)."""

    def __init__(self, robot: Robot, q: ArrayLike, x: ArrayLike) -> None: ...
    @property
    def q(self) -> FloatArray: ...
    @property
    def x(self) -> FloatArray: ...
    @property
    def pose(self) -> FloatArray:
        """(N, 4, 4) homogeneous poses: rotation = FK of ``q``, translation = ``x``."""
    @property
    def robot(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def collision_free(self) -> bool: ...
    def __len__(self) -> int: ...
    def split(self, train: float = 0.8, val: float = 0.1) -> tuple["Dataset", "Dataset", "Dataset"]: ...
    def save(self, path: Union[str, PathLike[str]]) -> None: ...
    @staticmethod
    def load(path: Union[str, PathLike[str]], robot: Optional[Robot] = None) -> "Dataset": ...

def generate_dataset(robot: Robot, n: int, seed: int = 0, collision_free: bool = True) -> Dataset: ...

class PsoConfig:
    """Particle-swarm settings: particles, iterations, inertia, c_p, c_g, velocity_clamp,
    tol, patience, target_cost, seed."""

    def __init__(self, **kwargs: Any) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    def replace(self, **kwargs: Any) -> "PsoConfig": ...
    def __getattr__(self, name: str) -> Any: ...

class TrainConfig:
    """Training configuration. Defaults: the paper's GAN-PSO (Table 2) plus mode codes with
    winner-takes-all and the FK-consistency term; ``codes=0, wta_weight=0, fk_weight=0,
    pull_weight=10, refine_fraction=1`` is the published recipe."""

    def __init__(self, **kwargs: Any) -> None: ...
    @staticmethod
    def paper(mode: str = "gan-pso") -> "TrainConfig":
        """The paper's recipe as published (noise-only generator, no FK term, no codes)."""
    def to_dict(self) -> dict[str, Any]: ...
    def replace(self, **kwargs: Any) -> "TrainConfig": ...
    def __getattr__(self, name: str) -> Any: ...

class Solutions:
    """Distinct IK solutions of a batch of targets."""

    @property
    def q(self) -> FloatArray: ...
    @property
    def position_error(self) -> FloatArray: ...
    @property
    def orientation_error(self) -> FloatArray: ...
    @property
    def collision(self) -> BoolArray: ...
    @property
    def valid(self) -> BoolArray: ...
    @property
    def reachable(self) -> Union[BoolArray, bool]: ...
    @property
    def count(self) -> Union[npt.NDArray[np.int64], int]: ...
    @property
    def evaluations(self) -> int:
        """Cost evaluations of the particle swarms the solve ran, over all targets: the swarm
        refinement of position targets; for pose targets only the last-resort swarm (0 when
        the Levenberg–Marquardt polish solved every target, which it usually does)."""

class IkModel:
    """A trained conditional generator with its robot, config and history."""

    def predict(self, x: ArrayLike, n_samples: int = 1, seed: int = 0) -> FloatArray:
        """Raw generator samples for targets: positions (N, 3) or, for a pose model, poses
        (N, 4, 4) / position + quaternion (N, 7) with (qx, qy, qz, qw). Each angle is put into
        its joint's limits: a whole turn when that reaches them, the Euler flip
        (q[k] + pi, -q[k+1], q[k+2] + pi) of a triple whose axes meet (the Panda's shoulder) when
        that reaches them with the same pose, else clamped onto the nearer limit."""
    @property
    def target(self) -> str: ...
    def solve(
        self,
        x: ArrayLike,
        n_solutions: int = 8,
        refine: str = "pso",
        seed: int = 0,
        candidates: int = 0,
        tol: float = 1e-6,
        distinct: Optional[float] = None,
        explore: int = 8,
        tol_rot: float = 1e-6,
        seeds: str = "generator",
    ) -> Solutions:
        """Distinct collision-free solutions, valid within ``tol`` m (and ``tol_rot`` rad
        for poses). Pose targets seed the polish by ``seeds``: "generator" (the model's
        samples), or the ablations "uniform" (uniform draws in the joint box) and "zero" (the
        zero configuration clamped into the limits first, then uniform draws)."""
    def trajectory(
        self,
        path: ArrayLike,
        dt: float = 0.01,
        max_step: float = 0.2,
        tol: float = 1e-6,
        seed: int = 0,
        tol_rot: float = 1e-6,
    ) -> dict[str, Any]: ...
    @property
    def history(self) -> dict[str, FloatArray]: ...
    @property
    def code_order(self) -> list[int]:
        """With ``order_codes``: the training-time number of each code, best first; [] if the
        codes were not reordered."""
    def with_codes_ordered(self) -> "IkModel":
        """This model with its codes renumbered best first (as ``order_codes=True`` ends
        training); the model itself is unchanged."""
    @property
    def code_error_median(self) -> FloatArray:
        """With ``order_codes``: each code's median raw position error (m), ascending."""
    def with_correction(
        self,
        dataset: Dataset,
        hidden: Sequence[int] = (128, 128),
        epochs: int = 25,
        lr: float = 1e-3,
        lr_decay: float = 0.9,
        margin: float = 0.005,
    ) -> "IkModel":
        """This pose model with a correction pass fitted to its generator on ``dataset``'s
        training split. ``predict`` then returns the corrected samples (a sample keeps its
        first-pass value where the pass would raise its pose error or bring it into
        contact); the solver keeps seeding from the first pass. The model itself is
        unchanged."""
    @property
    def correct_val_error_median(self) -> FloatArray:
        """With the correction pass: its fit's validation median position error (m), before
        the fit (entry 0) and after each epoch; empty without the pass."""
    @property
    def correct_loss(self) -> FloatArray:
        """With the correction pass: its fit's mean loss in each epoch; empty without it."""
    @property
    def robot(self) -> Robot:
        """A copy of the model's robot (each access makes one): changing it does not change
        the model — pass it to ``with_robot`` for that."""
    def with_robot(self, robot: Robot) -> "IkModel":
        """This model with ``robot``'s collision scene (link radii, allowed pairs, ground,
        obstacles); the kinematics must be the model's own (``InvalidValueError``)."""
    @property
    def config(self) -> TrainConfig: ...
    @property
    def dof(self) -> int: ...
    def save(self, path: Union[str, PathLike[str]]) -> None: ...
    @staticmethod
    def pretrained(name: str) -> "IkModel":
        """A pose model shipped in the package: "ur5" or "panda"."""
    @staticmethod
    def load(path: Union[str, PathLike[str]]) -> "IkModel": ...

def train(
    robot: Robot,
    dataset: Dataset,
    config: Optional[TrainConfig] = None,
    progress: bool = True,
    callback: Optional[Callable[[dict[str, Any]], Optional[bool]]] = None,
    checkpoint: Optional[Union[str, PathLike[str]]] = None,
    checkpoint_every: int = 0,
    resume: bool = False,
) -> IkModel: ...
def pso_minimize(
    f: Union[str, Callable[[FloatArray], ArrayLike]],
    bounds: Union[ArrayLike, tuple[ArrayLike, ArrayLike]],
    config: Optional[PsoConfig] = None,
    init: Optional[ArrayLike] = None,
    **kwargs: Any,
) -> dict[str, Any]: ...
def tune(
    robot: Robot,
    dataset: Dataset,
    config: Optional[TrainConfig] = None,
    particles: int = 8,
    iterations: int = 4,
    epochs: int = 20,
    lr_min: float = 1e-4,
    lr_max: float = 1e-2,
    width_min: int = 16,
    width_max: int = 256,
    seed: int = 0,
) -> dict[str, Any]: ...
def num_threads() -> int: ...
def set_memory_budget(bytes: int) -> None: ...
def memory_budget() -> int: ...
def tune_bounds(
    lr_min: float = 1e-4, lr_max: float = 1e-2, width_min: int = 16, width_max: int = 256
) -> tuple[list[float], list[float]]: ...
def tune_decode(
    position: ArrayLike, lr_min: float = 1e-4, lr_max: float = 1e-2, width_min: int = 16, width_max: int = 256
) -> tuple[float, int]: ...
def tune_trial(
    robot: Robot,
    dataset: Dataset,
    config: Optional[TrainConfig],
    lr: float,
    width: int,
    epochs: int,
    threads: Optional[int] = None,
) -> float: ...

class Swarm:
    """A particle swarm driven one batch at a time: ask() -> (P, d) positions or None once
    finished, tell(costs (P,)). Same steps as pso_minimize for swarm_index=0; picklable."""

    def __init__(
        self,
        bounds: Union[ArrayLike, tuple[ArrayLike, ArrayLike]],
        config: Optional[PsoConfig] = None,
        init: Optional[ArrayLike] = None,
        swarm_index: int = 0,
        **kwargs: Any,
    ) -> None: ...
    def ask(self) -> Optional[FloatArray]: ...
    def tell(self, costs: ArrayLike) -> None: ...
    @property
    def iteration(self) -> int: ...
    @property
    def finished(self) -> bool: ...
    @property
    def particles(self) -> int: ...
    @property
    def dim(self) -> int: ...
    @property
    def config(self) -> PsoConfig: ...
    def result(self) -> Optional[dict[str, Any]]: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> Swarm: ...

def error_stats(errors: Sequence[float], skip_nan: bool = False) -> dict[str, float]: ...
def grmse_percent(errors: Sequence[float], reach: float, skip_nan: bool = False) -> float: ...
def branch_coverage(robot: Robot, x: ArrayLike, q: ArrayLike, tol_q: float = 0.1, tol_x: float = 1e-3) -> float: ...
def centroid_gap(robot: Robot, x: ArrayLike, q: ArrayLike) -> float: ...
def mmd2(a: ArrayLike, b: ArrayLike, sigma: float = 0.5) -> float: ...
def ur_branch_coverage(
    robot: Robot, poses: ArrayLike, q: ArrayLike, tol_q: float = 1e-3, merge: float = 0.0
) -> float: ...
def collision_rate(robot: Robot, q: ArrayLike) -> float: ...
def evaluate(
    model: IkModel,
    n: int = 1000,
    seed: int = 999,
    n_solutions: int = 8,
    explore: int = 8,
    x: Optional[ArrayLike] = None,
) -> dict[str, Any]:
    """The evaluation ``ganpso eval --json`` prints: raw generator and refined solver, on
    ``n`` held-out targets drawn with ``seed``, or on ``x``: positions (N, 3), or for a pose
    model poses (N, 4, 4) / position + quaternion (N, 7)."""
def cli_main(argv: list[str]) -> Union[int, tuple[str, list[str]]]: ...
def run_config_defaults() -> dict[str, Any]: ...
def load_run_config(path: Union[str, PathLike[str]]) -> dict[str, Any]: ...
def load_sweep_file(path: Union[str, PathLike[str]]) -> dict[str, Any]: ...
