"""The planning parameters and the planning request: light, so a server can validate them.

This module imports no geometry library (no trimesh, Embree or fcl): the HTTP service
(:mod:`planner.service.http`) checks a request's parameters in its own process with the very
classes ``ppgp plan`` builds, and the work happens in worker processes.

A planning request (``POST /v1/plans``, :func:`request_document`) is a JSON object: ``gripper``
(a preset name, see ``ppgp grippers``, or a ``ppgp.gripper/1`` object) and any of the fields of
:class:`PlanParams` (but ``robustness``) and of :class:`RobustnessParams`, flat; a field left
out keeps its default. :func:`read_request` turns it back into the gripper and the parameters,
refusing unknown keys and every value ``ppgp plan`` would refuse, with the same message.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from grippers import ParallelJawGripper, list_presets, load_gripper
from grippers.errors import GripperError
from planner.errors import PpgpError
from planner.validate import check_bool, check_int, check_real

DEFAULT_CAP = 20_000
"""Most candidate contacts (an area-weighted subsample above it)."""

DEFAULT_BACKOFF = 0.10
"""Approach back-off (m): Dex-Net backs off 0 to 0.1 m."""

DEFAULT_CLEARANCE = 0.01
"""Extra jaw opening over the grasp width (m), split evenly between the two fingers."""

DEFAULT_MARGIN = 0.002
"""How far (m) the grown gripper boxes keep the approach from the masked surface in planning
(``--clearance-margin``; the table is an exact plane in physics too, so the margin is not kept
from it: :mod:`planner.service.collision`). The physics body's convex pieces bulge 0.4-2.4 mm
past the true surface; at 2 mm the bbox and hull approach collisions of shared12 in physics
fell from 1.25 % and 0.0 % to 0.0 % (docs/results.md). A pose where the margin costs the best
grasp more than :data:`MARGIN_COST` is planned at half of it, or without it where half leaves no
grasp (ariac_gasket lying flat: its rim is thinner than the fingers' reach); its grasps.json
pose records the ``clearance_margin`` it kept and its ``margin_test``."""

MARGIN_COST = 0.1
"""The most the clearance margin may lower the best metric of a pose's grasps (P_F or P_S)
before the pose is planned at half the margin (or, where half leaves no grasp, without it).
Tested only where the walk with the margin went through every candidate (it accepted fewer than
``n``); it decides as if each best were over every candidate that is collision-free at that
margin and closes on public faces, whatever tau (it stops looking once the answer is known), so
it depends on geometry and the metric only and halves the same poses at every tau. ariac_pulley lying flat is the case it was made for: the 2 mm margin
lowers its best P_F from 0.60 to 0.44 (its best grasps reach into the web between rim and hub,
0.8-1.8 mm from the walls, and lift 9 of 10 in physics; those the margin leaves fall out), and
1 mm keeps 0.60. Half, not none: v_pulley's grasps that only a zero margin admits graze its
groove (10-20 micrometres) and hit the physics body on the way in (docs/results.md)."""

OBJECT_NOISE = {"pf": "isotropic", "ps": "in_plane"}
"""The object noise model of each metric: P_F perturbs the object in 3-D about its centre of
mass (Dex-Net), P_S in the table plane of the stable pose."""

BATCH_COLUMNS = 1 << 18
"""Most noisy closings (grasps x samples) per vectorised step of P_F: the grasps per step
shrink as ``samples`` grows, so a step's arrays stay near 60 MB whatever the samples."""

MAX_SAMPLES = BATCH_COLUMNS
"""Most Monte-Carlo samples per grasp: one grasp's noise must fit one step."""

MAX_MU = 10.0
"""Largest mean friction coefficient accepted (a friction cone of 84 degrees)."""

METRICS = ("pf", "ps")
"""The robustness metrics that threshold and rank grasps (``--metric``): P_F, force closure
under noise (the paper's), and P_S, force closure with a collision-free approach under the
in-plane noise of the stable pose (:func:`planner.service.robustness.probability_success`)."""

MAX_MARGIN = 0.01
"""Largest clearance margin accepted (m)."""


@dataclass(frozen=True)
class RobustnessParams:
    """Monte-Carlo settings for P_F (defaults: the paper and Dex-Net 1.0).

    samples : int >= 1, Monte-Carlo samples per grasp
    mu : float >= 0, mean Coulomb friction coefficient
    sigma_object_translation, sigma_gripper_translation : float >= 0, metres (per axis)
    sigma_object_rotation, sigma_gripper_rotation : float >= 0, radians (per axis of xi)
    sigma_mu : float >= 0, standard deviation of the friction coefficient
    """

    samples: int = 25
    mu: float = 0.5
    sigma_object_translation: float = 0.005
    sigma_object_rotation: float = 0.1
    sigma_gripper_translation: float = 0.005
    sigma_gripper_rotation: float = 0.1
    sigma_mu: float = 0.1

    def __post_init__(self):
        check_int(self.samples, "--samples", "the Monte-Carlo samples per grasp", 1, MAX_SAMPLES,
                  hint="25 is the paper's")
        check_real(self.mu, "--mu", "the mean friction coefficient", 0.0, MAX_MU,
                   hint="0.5 is Dex-Net's")
        for name in ("sigma_object_translation", "sigma_object_rotation",
                     "sigma_gripper_translation", "sigma_gripper_rotation", "sigma_mu"):
            check_real(getattr(self, name), f"robustness parameter {name}", "a standard deviation",
                       0.0)


@dataclass(frozen=True)
class PlanParams:
    """Parameters of Algorithm 1 (defaults: DESIGN.md, from the paper unless noted).

    n : int >= 1, grasps per stable pose
    tau : float in [0, 1], keep grasps whose metric (P_F or P_S) exceeds tau
    metric : ``"pf"`` or ``"ps"`` (:data:`METRICS`), the robustness that thresholds and ranks
    eps : float > 0, edge length threshold of the subdivision (m)
    min_prob : float in [0, 1), plan the stable poses with at least this probability
    keep_fallen : bool, also plan the poses the owner placed in physics and saw fall over
        (``stands`` false in the package); by default they are skipped
    min_width : float >= 0, narrowest grasp (m); below it the jaws would pinch a sliver
    contact_cap : int >= 1, most candidate contacts (area-weighted subsample above it)
    backoff : float, approach distance checked for collisions (m)
    clearance : float, jaw opening beyond the grasp width (m)
    clearance_margin : float >= 0, how far the swept gripper boxes keep from the masked surface
        (m), in the nominal check and in P_S (each box grown by it on every side; not from the
        table); halved for a pose where it costs the best grasp more than
        :data:`MARGIN_COST`, and waived where half of it leaves no grasp
    seed : int >= 0
    robustness : RobustnessParams (samples, mu, sigmas)
    """

    n: int = 10000
    tau: float = 0.01
    metric: str = "pf"
    eps: float = 0.02
    min_prob: float = 0.01
    keep_fallen: bool = False
    min_width: float = 0.002
    contact_cap: int = DEFAULT_CAP
    backoff: float = DEFAULT_BACKOFF
    clearance: float = DEFAULT_CLEARANCE
    clearance_margin: float = DEFAULT_MARGIN
    seed: int = 0
    robustness: RobustnessParams = field(default_factory=RobustnessParams)

    def __post_init__(self) -> None:
        check_int(self.n, "--n", "the number of grasps per stable pose", low=1)
        check_real(self.tau, "--tau", "the robustness threshold", 0.0, 1.0, hint="e.g. 0.01")
        if self.metric not in METRICS:
            raise PpgpError(f"--metric {self.metric!r}: give pf (force closure under noise) or "
                            "ps (force closure and a collision-free approach)")
        check_real(self.eps, "--eps", "the edge length threshold in metres", 0.0, low_open=True,
                   hint="e.g. 0.02")
        check_real(self.min_prob, "--min-prob", "the stable pose threshold", 0.0, 1.0,
                   high_open=True, hint="e.g. 0.01")
        check_bool(self.keep_fallen, "--keep-fallen")
        check_real(self.min_width, "plan parameter min_width", "the narrowest grasp in metres",
                   0.0, hint="e.g. 0.002")
        check_int(self.contact_cap, "plan parameter contact_cap", "the most candidate contacts",
                  low=1)
        check_real(self.backoff, "plan parameter backoff",
                   "the approach distance checked in metres", 0.0, 1.0, hint="e.g. 0.1")
        check_real(self.clearance, "plan parameter clearance",
                   "the jaw opening beyond the grasp width in metres", 0.0, 1.0,
                   hint="e.g. 0.01")
        check_real(self.clearance_margin, "--clearance-margin",
                   "the distance the approach keeps from the part and the table in metres", 0.0,
                   MAX_MARGIN, hint=f"e.g. {DEFAULT_MARGIN}")
        check_int(self.seed, "--seed", "the seed", low=0)
        if not isinstance(self.robustness, RobustnessParams):
            raise PpgpError(f"plan parameter robustness {self.robustness!r}: give "
                            "RobustnessParams")

    def to_dict(self) -> dict:
        """The parameters as recorded in grasps.json: the fields, with the metric's object
        noise model in ``robustness.object_noise`` (:data:`OBJECT_NOISE`)."""
        record = asdict(self)
        record["robustness"]["object_noise"] = OBJECT_NOISE[self.metric]
        return record


def planned_poses(package, min_prob: float, keep_fallen: bool = False) -> list:
    """The (index, pose) of the package's stable poses that are planned: those with
    probability >= ``min_prob`` that did not fall over when the owner placed them
    (``stands`` is not False), or all of those with ``keep_fallen`` (PpgpError when there is
    none). ``package`` is an :class:`~planner.package.UploadPackage`."""
    poses = [(i, p) for i, p in enumerate(package.poses) if p.probability >= min_prob]
    if not poses:
        raise PpgpError(f"no stable pose of the package has probability >= {min_prob}: "
                        "lower --min-prob")
    standing = [(i, p) for i, p in poses if keep_fallen or p.stands is not False]
    if not standing:
        raise PpgpError(f"every stable pose with probability >= {min_prob} fell over when "
                        "placed in physics: lower --min-prob, or plan them with --keep-fallen")
    return standing


# ------------------------------------------------------------------------ the planning request

_PLAN_FIELDS = tuple(f.name for f in fields(PlanParams) if f.name != "robustness")
_ROBUSTNESS_FIELDS = tuple(f.name for f in fields(RobustnessParams))
REQUEST_KEYS = ("gripper", *_PLAN_FIELDS, *_ROBUSTNESS_FIELDS)
"""The keys a planning request may have (every one optional)."""


def request_document(gripper: str | ParallelJawGripper, params: PlanParams) -> dict:
    """The planning request of ``gripper`` (a preset name, or a gripper: sent whole) and
    ``params``: every field, so the service plans with exactly these values."""
    record = asdict(params)
    robustness = record.pop("robustness")
    return {"gripper": gripper if isinstance(gripper, str) else gripper.to_dict(),
            **record, **robustness}


def request_gripper(value) -> ParallelJawGripper:
    """The gripper of a request: a preset name (never a path: a service reads no file a
    client names) or a ``ppgp.gripper/1`` object. GripperError if it is neither."""
    if isinstance(value, str):
        if value not in list_presets():
            raise GripperError(f"unknown gripper preset {value!r}: give one of "
                               f"{', '.join(list_presets())}, or a ppgp.gripper/1 object")
        return load_gripper(value)
    if isinstance(value, dict):
        return ParallelJawGripper.from_dict(value)
    raise GripperError(f"gripper {value!r}: give a preset name or a ppgp.gripper/1 object")


def read_request(record) -> tuple[ParallelJawGripper, PlanParams]:
    """The gripper and parameters of a planning request (:func:`request_document`); PpgpError
    or GripperError, one line, for an unknown key or a value ``ppgp plan`` would refuse."""
    if not isinstance(record, dict):
        raise PpgpError("the planning request must be a JSON object")
    unknown = sorted(set(record) - set(REQUEST_KEYS))
    if unknown:
        raise PpgpError(f"unknown planning parameter {unknown[0]!r}; known: "
                        f"{', '.join(REQUEST_KEYS)}")
    gripper = request_gripper(record.get("gripper", "franka_hand"))
    robustness = RobustnessParams(**{k: record[k] for k in _ROBUSTNESS_FIELDS if k in record})
    params = PlanParams(**{k: record[k] for k in _PLAN_FIELDS if k in record},
                        robustness=robustness)
    return gripper, params
