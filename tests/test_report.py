"""The report writer on a hand-made ppgp.metrics/1 dict: offline HTML linking only files that exist,
CSV tables carrying the numbers, the paper's Table I beside ours, identical bytes on a rewrite."""

from __future__ import annotations

import csv
import shutil
from html.parser import HTMLParser
from urllib.parse import unquote

import pytest

from sim.evaluation.calibration_set import calibration_metrics
from sim.evaluation.figures import reliability_png
from sim.evaluation.report import write_report

METHODS = ("unmasked", "delete", "bbox", "hull")
PAPER = {"delete": {"mean_coverage": 0.79, "pct_collision_true": 6.9, "similarity": 1.05},
         "bbox": {"mean_coverage": 0.70, "pct_collision_true": 0.0, "similarity": 2.60},
         "hull": {"mean_coverage": 0.74, "pct_collision_true": 0.0, "similarity": 3.22}}
# Our Table I: (mean_coverage, pct_collision_true, similarity, lift_success) per method.
OURS = {"unmasked": (0.9375, 0.0, None, 0.95), "delete": (0.8125, 12.5, 0.875, 0.75),
        "bbox": (0.5625, 0.0, 0.625, 0.8), "hull": (0.6875, 0.0, 0.75, 0.85)}


def _method_record(part_index: int, method_index: int) -> dict:
    grasps = 8 + part_index
    collide = 1 if METHODS[method_index] == "delete" else 0
    coverage = 0.5 + 0.125 * method_index - 0.0625 * part_index
    return {"grasps": grasps, "coverage_top_pose": coverage,
            "coverage_poses": [{"pose_id": pose, "probability": 0.5 - 0.25 * pose, "grasps": grasps,
                                "executable": 100 + pose, "coverage": coverage - 0.01 * pose}
                               for pose in range(2)],
            "collision_true": collide, "pct_collision_true": 100.0 * collide / grasps,
            "trials": 4, "success": 3, "lift_success": 0.75, "approach_collisions": collide,
            "pct_collision_physics": 25.0 * collide, "outcomes": {"lifted": 3, "dropped": 1 - collide,
                                                                  **({"approach_collision_part": 1} if collide else {})},
            "similarity": None if method_index == 0 else 0.6 + 0.1 * method_index,
            "distortion": None if method_index == 0 else {"chamfer_mm": 0.25 * method_index,
                                                          "volume_ratio": None},
            "package_faces": None if method_index == 0 else 1000 + method_index}


def _metrics() -> dict:
    parts = [{"name": name, "file": f"{name}.stl", "units": "mm", "gamma": 0.125 * (i + 1),
              "faces": 2000 + i, "top_pose": 0,
              "methods": {m: _method_record(i, j) for j, m in enumerate(METHODS)}}
             for i, name in enumerate(("alpha_part", "beta_part"))]
    bins = [{"lo": i / 10, "hi": (i + 1) / 10, "count": 0 if i < 8 else 8,
             "mean_p_f": None if i < 8 else i / 10 + 0.05, "success_rate": None if i < 8 else 0.75}
            for i in range(10)]
    return {
        "format": "ppgp.metrics/1",
        "campaign": {"name": "unit", "seed": 0, "n": 100, "sim_grasps": 4, "tau": 0.01,
                     "methods": ["delete", "bbox", "hull"], "gripper": "franka_hand",
                     "executable_sample": 5000, "parts": 2},
        "paper_table1": PAPER,
        "table1": {m: {"mean_coverage": cov, "mean_coverage_poses": cov - 0.0625,
                       "pct_collision_true": pct, "pct_collision_physics": pct / 2,
                       "lift_success": lift, "similarity": sim, "parts": 2, "parts_with_grasps": 2,
                       "grasps": 17, "trials": 8}
                   for m, (cov, pct, sim, lift) in OURS.items()},
        "per_part": parts,
        "figure6": {"privacy_coverage": [], "robustness_coverage": []},
        "calibration": {"set": None, "pooled": None, "methods": {},
                        "top_k": {"trials": 16, "positives": 12, "brier": 0.1875, "roc_auc": 0.5,
                                  "bins": bins}},
        "figures": {"figure6_privacy": "figure6_privacy.png",
                    "figure6_robustness": "figure6_robustness.png",
                    "calibration": "calibration.png",
                    "figure7": [{"part": "alpha_part", "file": "figure7_alpha_part.png"},
                                {"part": "beta_part", "file": "figure7_beta_part.png"}]},
        "findings": {"delete_collides": {"claim": "deleting lets planned grasps collide",
                                         "holds": True, "reason": "12.5 % collide (paper: 6.9 %)."},
                     "hull_covers_more_than_bbox": {"claim": "hull keeps more coverage than bbox",
                                                    "holds": False, "reason": "0.688 against 0.562."}},
    }


TIMINGS = {"format": "ppgp.timings/1",
           "per_part": [{"name": "alpha_part", "methods": {"hull": {"mask": 0.5, "audit": 1.25, "plan": 3.0,
                                                                   "executable": 2.0, "simulate": 10.0}}}]}


@pytest.fixture(scope="module")
def figure(tmp_path_factory):
    """A real calibration PNG, copied into report folders as the one rendered figure."""
    path = tmp_path_factory.mktemp("fig") / "calibration.png"
    reliability_png(_metrics()["calibration"]["top_k"], path, dpi=30)
    return path


def _report(folder, figure, timings=None):
    folder.mkdir()
    shutil.copy(figure, folder / "calibration.png")
    write_report(folder, _metrics(), timings)
    return folder


def _rows(path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.targets: list[str] = []
        self.tags: set[str] = set()

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        self.targets += [value for name, value in attrs if name in ("href", "src")]


def test_html_references_only_files_in_the_folder(tmp_path, figure):
    folder = _report(tmp_path / "report", figure)
    text = (folder / "index.html").read_text()
    parser = _Links()
    parser.feed(text)
    assert parser.targets and all((folder / unquote(t)).is_file() for t in parser.targets)
    assert "calibration.png" in parser.targets  # the figure that exists is shown ...
    assert "figure7_alpha_part.png" not in parser.targets  # ... the ones not rendered are not
    assert {"table1.csv", "per_part.csv", "calibration.csv", "coverage_poses.csv", "summary.md"} <= set(parser.targets)
    assert "timings.csv" not in parser.targets and not (folder / "timings.csv").exists()
    assert "http://" not in text and "https://" not in text and "script" not in parser.tags
    assert "deleting lets planned grasps collide: holds." in text
    assert "hull keeps more coverage than bbox: does not hold." in text


def test_csv_tables_carry_the_numbers(tmp_path, figure):
    folder = _report(tmp_path / "report", figure)
    table1 = {row["method"]: row for row in _rows(folder / "table1.csv")}
    assert list(table1) == list(METHODS)
    assert table1["hull"]["mean_coverage"] == "0.687500"
    assert table1["delete"]["pct_collision_true"] == "12.500000"
    assert table1["delete"]["paper_pct_collision_true"] == "6.900000"
    assert table1["hull"]["paper_similarity"] == "3.220000"
    assert table1["unmasked"]["similarity"] == "" and table1["unmasked"]["paper_mean_coverage"] == ""
    assert table1["bbox"]["trials"] == "8"

    per_part = _rows(folder / "per_part.csv")
    assert [(r["name"], r["method"]) for r in per_part] == [
        (p, m) for p in ("alpha_part", "beta_part") for m in METHODS]
    beta_delete = per_part[5]
    assert float(beta_delete["coverage_top_pose"]) == pytest.approx(0.5 + 0.125 - 0.0625)
    assert float(beta_delete["pct_collision_true"]) == pytest.approx(100 / 9, abs=1e-6)
    assert beta_delete["outcomes.approach_collision_part"] == "1" and beta_delete["outcomes.dropped"] == "0"
    assert beta_delete["distortion.chamfer_mm"] == "0.250000" and beta_delete["distortion.volume_ratio"] == ""
    assert per_part[0]["outcomes.approach_collision_part"] == "0"  # absent outcome: 0 trials
    assert per_part[0]["gamma"] == "0.125000" and per_part[0]["faces"] == "2000"

    poses = _rows(folder / "coverage_poses.csv")
    assert len(poses) == 2 * 4 * 2
    assert poses[3] == {"name": "alpha_part", "method": "delete", "pose_id": "1", "probability": "0.250000",
                        "grasps": "8", "executable": "101", "coverage": "0.615000"}

    bins = _rows(folder / "calibration.csv")
    assert [b["count"] for b in bins] == ["0"] * 8 + ["8", "8"]
    assert bins[0]["mean_p_f"] == "" and bins[9]["mean_p_f"] == "0.950000" and bins[9]["hi"] == "1.000000"


def test_summary_puts_the_paper_beside_ours(tmp_path, figure):
    folder = _report(tmp_path / "report", figure)
    lines = (folder / "summary.md").read_text().splitlines()

    def row(name: str) -> list[str]:
        line = next(line for line in lines if line.startswith(f"| {name} |"))
        return [cell.strip() for cell in line.strip("|").split("|")]

    # method, alpha ours, alpha paper, % collision ours, paper, similarity ours, paper, ...
    assert row("Mesh deletion")[:7] == ["Mesh deletion", "0.812", "0.79", "12.5", "6.9", "0.875", "1.05"]
    assert row("Bounding box")[:7] == ["Bounding box", "0.562", "0.70", "0.0", "0.0", "0.625", "2.60"]
    assert row("Convex hull")[:7] == ["Convex hull", "0.688", "0.74", "0.0", "0.0", "0.750", "3.22"]
    assert row("Unmasked (baseline)")[:7] == ["Unmasked (baseline)", "0.938", "n/a", "0.0", "n/a", "n/a", "n/a"]
    text = "\n".join(lines)
    assert "![" in text and "(calibration.png)" in text and "figure6_privacy.png" not in text
    assert ("- deleting lets planned grasps collide: holds. 12.5 % collide (paper: 6.9 %). Why: "
            "the planner saw a hole where the private zone is and planned through it.") in lines
    assert "Brier 0.1875" in text and "No calibration set" in text


def _calibration_rows() -> list[dict]:
    """Trials of a calibration set: P_F 0.05..0.95 on two parts, four trials a grasp, the
    higher-P_F grasps succeeding more often, failures mostly approach collisions."""
    rows = []
    for part in ("alpha_part", "beta_part"):
        for grasp in range(10):
            for repeat in range(4):
                p_f = 0.05 + 0.1 * grasp
                success = repeat < round(4 * p_f)
                outcome = "success" if success else (
                    "approach_collision_part" if repeat % 2 else "dropped_in_lift")
                rows.append({"part": part, "method": "hull", "pose_id": 0, "grasp_id": grasp,
                             "repeat": repeat, "p_f": p_f, "outcome": outcome})
    return rows


def test_the_calibration_section_states_the_set_with_intervals_and_ceilings(tmp_path, figure):
    rows = _calibration_rows()
    metrics = _metrics()
    metrics["calibration"].update(calibration_metrics(rows, ["hull"], 0, 10), set={
        "per_bin": 1, "bins": 10, "min_prob": None, "noise": "plan", "noise_scale": 0.25,
        "repeats": 4, "tug_k": 2.0, "sim_noise": False})
    folder = tmp_path / "report"
    folder.mkdir()
    write_report(folder, metrics)
    text = (folder / "summary.md").read_text()
    pooled = metrics["calibration"]["pooled"]
    auc, ceiling = pooled["auc"], pooled["auc"]["ceiling"]
    assert auc["value"] > 0.8  # success rises with P_F
    assert (f"P_F's pooled AUC {auc['value']:.2f} [{auc['lo']:.2f}, {auc['hi']:.2f}] against a "
            f"ceiling of {ceiling['mean']:.2f} [{ceiling['lo']:.2f}, {ceiling['hi']:.2f}]") in text
    causes = pooled["causes"]
    assert causes["failures"] == sum(r["outcome"] != "success" for r in rows)
    assert (f"{causes['not_modelled']['count']} of the {causes['failures']} failures" in text
            and "approach collisions, which P_F does not model" in text)
    bins = _rows(folder / "calibration.csv")
    assert [int(b["count"]) for b in bins] == [8] * 10
    assert all(float(b["success_lo"]) <= float(b["success_rate"]) <= float(b["success_hi"])
               for b in bins)


def test_same_metrics_same_bytes_and_timings_only_when_given(tmp_path, figure):
    first = _report(tmp_path / "a", figure)
    second = _report(tmp_path / "b", figure)
    names = sorted(p.name for p in first.iterdir())
    assert names == sorted(p.name for p in second.iterdir())
    assert all((first / n).read_bytes() == (second / n).read_bytes() for n in names)
    assert not [n for n in names if n.endswith(".tmp")]

    timed = _report(tmp_path / "timed", figure, TIMINGS)
    assert _rows(timed / "timings.csv") == [{"name": "alpha_part", "method": "hull", "mask": "0.500000",
                                             "audit": "1.250000", "plan": "3.000000",
                                             "executable": "2.000000", "simulate": "10.000000"}]
    assert "timings.csv" in (timed / "index.html").read_text()
    assert (timed / "table1.csv").read_bytes() == (first / "table1.csv").read_bytes()


def test_the_executable_sample_check_is_stated(tmp_path):
    metrics = _metrics()
    metrics["executable_sample_check"] = {
        "sample": 5000, "max_abs_difference": 0.0625,
        "mean_coverage": {m: 0.5 for m in metrics["table1"]},
        "mean_coverage_half_sample": {m: 0.5125 for m in metrics["table1"]}}
    write_report(tmp_path, metrics)
    summary = (tmp_path / "summary.md").read_text()
    assert "up to 5000 grasps per pose" in summary
    assert "Convex hull 0.500 / 0.512" in summary and "one part is 0.062" in summary
    assert "up to 5000 grasps per pose" in (tmp_path / "index.html").read_text()


def _page(tmp_path, metrics) -> str:
    tmp_path.mkdir()
    write_report(tmp_path, metrics)
    return (tmp_path / "index.html").read_text()


def test_the_explanations_follow_the_numbers(tmp_path):
    """Each sentence is chosen by the run's numbers: changing them changes what is said."""
    metrics = _metrics()
    page = _page(tmp_path / "a", metrics)
    # the hand-made run: every mask below the unmasked 0.9375, delete collides in 2 of 17
    assert ("mean alpha 0.938 planned on the unmasked part (17 grasps on the top pose) "
            "against delete 0.812 (17 grasps), bbox 0.562 (17 grasps), hull 0.688") in page
    assert "Masking costs coverage with delete, bbox, hull" in page
    assert "2 of 17 grasps planned on the delete package collide with the exact true mesh" in page
    assert "sees free space where the hidden geometry stands" in page
    assert "0 of 17 grasps planned on the hull package collide" in page
    # approach collisions: each method's count, and why the physics differs from the mesh
    assert "delete 2 of 8" in page and "unmasked 0 of 8" in page
    assert "convex decomposition (coacd)" in page and "bulge past concave true surfaces" in page
    assert "The unmasked plan, collision-free on the exact true mesh, had none" in page

    for part in metrics["per_part"]:  # now nothing collides and masking costs nothing
        for record in part["methods"].values():
            record["collision_true"] = record["approach_collisions"] = 0
            record["outcomes"] = {"lifted": 4}
    for row in metrics["table1"].values():
        row["mean_coverage"] = 0.9375
    metrics["campaign"]["coacd_threshold"] = 0.05
    metrics["per_part"][0]["methods"]["unmasked"]["approach_collisions"] = 3
    page = _page(tmp_path / "b", metrics)
    assert "No mask costs coverage here" in page and "Masking costs coverage" not in page
    assert "the deleted zone is not in the way of any planned grasp" in page
    assert "sees free space" not in page
    assert "coacd, threshold 0.05" in page
    assert "so its 3 approach collisions are that bulge (or the table)" in page


def test_the_findings_say_why(tmp_path):
    metrics = _metrics()
    metrics["figure6"] = {
        "privacy_coverage": [{"part": "alpha_part", "method": "hull", "points": [
            {"gamma": 0.0, "coverage": 0.9}, {"gamma": 0.125, "coverage": 0.7},
            {"gamma": 0.25, "coverage": 0.75}]}],
        "robustness_coverage": [{"part": "alpha_part", "method": "hull", "points": [
            {"tau": 0.0, "coverage": 0.8, "exact": True}, {"tau": 1.0, "coverage": 0.0,
                                                            "exact": True}]}]}
    page = _page(tmp_path / "a", metrics)
    # hull 0.688 against bbox 0.562 in table1, but the finding given says it does not hold:
    # the report explains the finding it is given, with the numbers of the table
    assert "hull keeps more coverage than bbox: does not hold." in page
    assert ("the hull and bbox plans are samples of n = 100 grasps from larger candidate "
            "sets") not in page  # 8 and 9 grasps < n: the plans are complete
    assert "with complete plans the box must block at least what the hull blocks" in page
    assert ("coverage never increases with privacy (alpha_part, hull masks of nested labels): "
            "does not hold. alpha 0.900 at gamma 0.000, 0.700 at gamma 0.125, 0.750 at gamma "
            "0.250") in page
    assert ("coverage never increases with the robustness threshold (alpha_part, hull): "
            "holds.") in page

    metrics["campaign"]["n"] = 8  # the plans hold n grasps: samples of larger sets
    page = _page(tmp_path / "b", metrics)
    assert "the hull and bbox plans are samples of n = 8 grasps" in page


def test_figure7_caption_names_the_plan_of_each_panel(tmp_path, figure):
    metrics = _metrics()
    metrics["figures"]["figure7"][0].update(method="hull", grasps_original=50, grasps_masked=8)
    folder = tmp_path / "report"
    folder.mkdir()
    shutil.copy(figure, folder / "figure7_alpha_part.png")
    write_report(folder, metrics)
    page = (folder / "index.html").read_text()
    assert ("Left: the true part, the private zone of the first label in blue, with the top 50 "
            "grasps (by P_F) of the unmasked plan") in page
    assert ("Right: the hull upload package, what the planner receives, its mask surface (the "
            "hull faces that replaced the private zone) in blue, with the top 8 grasps of the "
            "plan made on it; alpha = 0.875") in page
