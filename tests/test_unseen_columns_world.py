"""An unseen user world in the default run: a columns forest modelled outside the project
(trimesh cylinders between a floor and a roof, exported to OBJ), imported with `mjquad scene
import`, its track running towards +y (the forest policies were trained towards +x only),
planned and flown: by the planner, which knows the map, and by the shipped generalizing policy
(policies/mixed_random.npz, through `mjquad generalize --tracks`), which has never seen it. When it
shipped it finished 10 of 10 here at 9.66 m/s; forest_random, trained on forests flown towards +x
only, finishes 0 of 10 (README, Generalization)."""

import csv

from mjquad.cli import main as mjquad_main
from mjquad.evaluation.evaluate import evaluate
from mjquad.paths import policies_dir
from user_world import columns_meshes, write_obj

RUNS = 10

TRACK = """\
description: Along the columns hall, towards +y, under its roof.
scene: columns
clearance_m: 0.2
start:
  position: [0.0, 0.0, 1.5]
  yaw_deg: 90
waypoints:
  - position: [0.0, 4.0, 1.5]
    yaw_deg: 90
    tolerance: 1.0
  - position: [0.0, 10.0, 2.0]
    yaw_deg: 90
    tolerance: 1.0
  - position: [0.0, 16.0, 1.5]
    direction: [0, 1, 0]
    tolerance: 1.0
"""


def test_an_imported_columns_world_towards_plus_y_is_planned_and_flown(tmp_path, monkeypatch,
                                                                       capsys):
    user = tmp_path / "user"
    monkeypatch.setenv("MJQUAD_USER_DIR", str(user))
    write_obj(tmp_path / "columns.obj", columns_meshes())
    assert mjquad_main(["scene", "import", str(tmp_path / "columns.obj"),
                        "--resolution", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "flight volume [-4.0, -2.0, 0.0] .. [4.0, 18.0, 4.7] m" in out
    assert "roofs and ceilings (hidden in overview renders): Roof" in out
    (user / "tracks").mkdir()
    (user / "tracks" / "columns_0.yaml").write_text(TRACK)
    assert mjquad_main(["track", "plan", "columns_0"]) == 0

    evaluation = evaluate("polynomial", "columns_0", runs=RUNS, nthread=1)
    assert evaluation.summary.success_rate == 1.0
    assert evaluation.summary.mean_speed_mps > 4.0  # it flies the weave, not a crawl

    # The generalizing policy, on a world and heading it has never seen; `mjquad generalize`
    # takes the imported scene's track by name.
    policy = policies_dir() / "mixed_random.npz"
    assert mjquad_main(["generalize", "--policy", str(policy), "--forests", "0", "--tracks",
                        "columns_0", "--track-runs", str(RUNS), "--threads", "1",
                        "--out", str(tmp_path / "generalize")]) == 0
    with (tmp_path / "generalize" / "generalization.csv").open() as handle:
        (row,) = csv.DictReader(handle)
    assert (row["pilot"], row["evaluation_set"], int(row["runs"])) == ("mixed_random", "columns_0", RUNS)
    assert float(row["success_rate"]) >= 0.8, row
    assert float(row["mean_speed_mps"]) > 8.0, row  # 9.66 m/s when it shipped
