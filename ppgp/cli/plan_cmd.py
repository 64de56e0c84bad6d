"""``ppgp plan``: Algorithm 1 on an upload package (the planning service's job)."""

from __future__ import annotations

import json

import click
from tqdm import tqdm

from grippers import list_presets, load_gripper
from planner.package import package_sha256, read_package
from planner.service.params import MAX_MU, MAX_SAMPLES, PlanParams, RobustnessParams
from planner.service.plan import plan_package
from planner.validate import pool_size
from ppgp.cli.app import say

DEFAULTS = PlanParams()


def gripper_option(func):
    return click.option("--gripper", default="franka_hand", show_default=True,
                        metavar="NAME|FILE",
                        help="Gripper preset (see 'ppgp grippers') or gripper JSON file.")(func)


@click.command("plan")
@click.argument("package_path", metavar="PACKAGE", type=click.Path(dir_okay=False))
@gripper_option
@click.option("--n", type=int, default=DEFAULTS.n, show_default=True,
              help="Grasps per stable pose.")
@click.option("--tau", type=float, default=DEFAULTS.tau, show_default=True,
              help="Keep grasps whose metric (P_F or P_S) is above tau.")
@click.option("--metric", default=DEFAULTS.metric, show_default=True, metavar="pf|ps",
              help="Robustness that thresholds and ranks: pf, force closure under noise (the "
                   "paper's); ps, force closure and a collision-free approach under the "
                   "stable pose's in-plane noise (records p_f and p_s from the same samples).")
@click.option("--clearance-margin", type=float, default=DEFAULTS.clearance_margin,
              show_default=True,
              help="Distance (m) the swept gripper boxes keep from the masked part (not the "
                   "table), in the collision check and in P_S.")
@click.option("--eps", type=float, default=DEFAULTS.eps, show_default=True,
              help="Subdivide until no edge is longer than this (m).")
@click.option("--samples", type=int, default=DEFAULTS.robustness.samples, show_default=True,
              help=f"Monte-Carlo samples per grasp for P_F or P_S (at most {MAX_SAMPLES}).")
@click.option("--mu", type=float, default=DEFAULTS.robustness.mu, show_default=True,
              help=f"Mean friction coefficient, in [0, {MAX_MU:g}].")
@click.option("--min-prob", type=float, default=DEFAULTS.min_prob, show_default=True,
              help="Plan the stable poses with at least this probability.")
@click.option("--keep-fallen", is_flag=True, default=False,
              help="Also plan the poses that fell over when the owner placed them in physics "
                   "('ppgp poses' stand check; skipped by default).")
@click.option("--seed", type=int, default=DEFAULTS.seed, show_default=True,
              help="Seed of every random step; same inputs and seed, same bytes.")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Processes for P_F (results do not depend on it); at most one per CPU.")
@click.option("--timing/--no-timing", default=False, show_default=True,
              help="Record each pose's wall-clock seconds in grasps.json (the file is then "
                   "no longer byte-identical across runs).")
@click.option("--service", metavar="URL", default=None,
              help="Plan on the planning service at URL ('ppgp serve', docs/service.md) "
                   "instead of here: the package is uploaded, the job polled, the grasps "
                   "downloaded (the same bytes as planning here).")
@click.option("--token-file", type=click.Path(dir_okay=False), default=None,
              help="With --service: the file holding your token  [default: $PPGP_TOKEN].")
@click.option("--job", "job_id", metavar="ID", default=None,
              help="With --service: resume job ID (printed when it was submitted) instead of "
                   "submitting again; it keeps the parameters it was submitted with.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Where to write grasps.json (format ppgp.grasps/1, see docs/formats.md).")
@click.pass_context
def plan_command(ctx, package_path, gripper, n, tau, metric, clearance_margin, eps, samples,
                 mu, min_prob, keep_fallen, seed, workers, timing, service, token_file, job_id, output):
    """Plan robust, collision-free grasps for each stable pose of PACKAGE (part.ppgp).

    The planner sees the upload package and nothing else: the masked mesh, its face roles and
    the stable poses. Grasps touch public faces only and are ranked by the metric. With
    --service URL the planning runs on a planning service, and only the package is sent.
    """
    params = PlanParams(n=n, tau=tau, metric=metric, eps=eps, min_prob=min_prob, keep_fallen=keep_fallen, seed=seed,
                        clearance_margin=clearance_margin,
                        robustness=RobustnessParams(samples=samples, mu=mu))
    pool_size(workers, 1)  # a bad count is refused before the package is read
    if service is None:
        if job_id is not None or token_file is not None:
            raise click.UsageError("--job and --token-file go with --service URL")
        package = read_package(package_path)
        hand = load_gripper(gripper)
        with tqdm(desc="candidates", unit="grasp", unit_scale=True, leave=False,
                  disable=None) as bar:
            def progress(looked, total):
                bar.total = total
                bar.update(looked)

            plan = plan_package(package, hand, params, workers=workers, timing=timing,
                                progress=progress)
        plan.write(output)
        document = plan.document
    else:
        for option in ("workers", "timing"):
            if ctx.get_parameter_source(option) != click.core.ParameterSource.DEFAULT:
                raise click.UsageError(f"--{option} is the service's to choose, not the "
                                       "client's: leave it out with --service")
        document = _plan_on_service(service, token_file, job_id, package_path, gripper,
                                    params, output)
    _report(document, output)


def _plan_on_service(url, token_file, job_id, package_path, gripper, params, output) -> dict:
    """Plan (or resume job ``job_id``) on the service at ``url`` and write its grasps.json
    to ``output``; its document."""
    from planner.jsonio import write_bytes_atomic
    from planner.owner.client import ServiceClient, ServiceError

    client = ServiceClient.connect(url, token_file)
    package = read_package(package_path)
    hand = load_gripper(gripper)  # a bad one is refused before anything is sent
    if job_id is None:  # a preset goes by name (the service's presets), a gripper file whole
        status = client.submit(package, gripper if gripper in list_presets() else hand, params)
        job_id = status["id"]
        say(f"job {job_id} submitted to {url} (resume with --job {job_id})")
    else:
        status = client.status(job_id)
        if status["package_sha256"] != package_sha256(package):
            raise ServiceError(f"job {job_id} was submitted with another package than "
                               f"{package_path}")
    with tqdm(desc="poses", unit="pose", leave=False, disable=None) as bar:
        def progress(status):
            p = status["progress"]
            bar.total = p["poses_total"]
            bar.n = p["poses_done"]
            bar.set_postfix_str(status["state"] + (
                f", {p['candidates_done']} of {p['candidates_total']} candidates"
                if "candidates_done" in p else ""))

        done = client.wait(job_id, progress)
    data = client.grasps(job_id, done)
    write_bytes_atomic(output, data)
    seconds = done["seconds"]
    say(f"job {job_id} done on the service: {seconds['queued']:.1f} s queued, "
        f"{seconds['running']:.1f} s planning")
    return json.loads(data)


def _report(document: dict, output) -> None:
    """Say what a plan found: its notes, the candidates and each pose's counts."""
    for note in document["notes"]:
        say(note)
    c = document["candidates"]
    say(f"{c['contacts']} contacts, {c['pairs_total']} pairs, {c['within_width']} within "
        f"{document['gripper']['max_opening'] * 1000:g} mm, {c['antipodal']} antipodal")
    metric, tau = document["parameters"]["metric"], document["parameters"]["tau"]
    for pose in document["poses"]:
        k = pose["counts"]
        say(f"pose {pose['pose_id']} (p = {pose['probability']:.3f}): {k['accepted']} grasps "
            f"from {k['evaluated']} candidates ({k['table_collision']} hit the table, "
            f"{k['mesh_collision'] + k['inside']} the part; of the rest {k['robust']} have "
            f"{'P_F' if metric == 'pf' else 'P_S'} > {tau} and {k['not_public']} of those close "
            "on mask surface)" + _waived(pose, document["parameters"]["clearance_margin"],
                                          metric))
    say(f"-> {output}")


def _waived(pose: dict, margin: float, metric: str) -> str:
    """The note of a pose planned at less than the plan's clearance margin (it cost the best
    grasp more than MARGIN_COST there, or left none), else nothing."""
    if pose["clearance_margin"] == margin:
        return ""
    test, name = pose["margin_test"], "P_F" if metric == "pf" else "P_S"
    why = ("left no grasp" if test["with"] is None else
           f"lowered the best {name} to {test['with']:.2f} ({test['without']:.2f} or more "
           "without it)")
    kept = pose["clearance_margin"]
    then = (f"at {kept * 1000:g} mm (best {test['half']:.2f})" if kept > 0 else "without it")
    return f"; the {margin * 1000:g} mm clearance margin {why}, so this pose is planned {then}"
