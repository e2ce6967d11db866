"""The demo command runs headless and writes its plot and summary."""

import json

from fepg.cli import main


def test_demo_writes_plot_and_summary(tmp_path, capsys):
    code = main(
        ["demo", "--out", str(tmp_path), "--paths", "4000", "--steps", "50", "--seed", "1",
         "--via-rollouts", "60", "--rhythmic-rollouts", "60"]
    )  # fmt: skip
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    # the demo's own check: the mean is within 4 standard errors of the closed form
    assert abs(summary["z_score"]) < 4
    assert summary["n_paths"] == 4000
    assert "wrote" in capsys.readouterr().out
    learned = json.loads((tmp_path / "learn.json").read_text())
    assert (tmp_path / "learn.png").stat().st_size > 10_000
    # 60 rollouts reduce the via-point error by far more than 90% (it is ~1e-6 after 14)
    via = learned["via_point"]
    assert via["final_metric"] < 0.1 * via["initial_metric"] and via["rollouts"] <= 60
