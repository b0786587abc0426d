"""`scripts/study_figure.py`: which runs each setting of an edge-validation file gives, and the
figure file it writes."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import study_figure  # noqa: E402  (a script module: importable once scripts/ is on the path)


@pytest.fixture
def study(tmp_path):
    runs = {"/r/noise_sigma=15": [{"total_wins": 70, "worst_ex_ratio": 1.1}],
            "/r/noise_sigma=7.5": [{"total_wins": 40, "worst_ex_ratio": 1.5},
                                   {"total_wins": 60, "worst_ex_ratio": 0.9}]}
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"folders": {k: {"runs": v} for k, v in runs.items()}}))
    return path


def test_settings_pick_folders_by_substring_with_a_label(study):
    assert [g for g, _ in study_figure.settings(str(study))] == ["noise_sigma=15",
                                                                 "noise_sigma=7.5"]
    (label, runs), = study_figure.settings(f"{study}:noise_sigma=7.5=σ 7.5")
    assert label == "σ 7.5" and [r["total_wins"] for r in runs] == [40, 60]
    with pytest.raises(ValueError, match="2 folders match"):
        study_figure.settings(f"{study}:noise_sigma=spread")


def test_main_writes_the_figure_and_refuses_a_missing_file(study, tmp_path, capsys):
    out = tmp_path / "fig" / "seeds.png"
    assert study_figure.main([str(study), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not list(out.parent.glob("*.tmp*"))
    assert study_figure.main([str(tmp_path / "none.json"), "--out", str(out)]) == 2
    assert "none.json" in capsys.readouterr().err
