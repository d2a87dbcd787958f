"""Every example runs (headless, small settings)."""

import importlib.util
import json
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load_example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_example_is_covered():
    assert {p.stem for p in EXAMPLES.glob("*.py")} == {"lasa_seds", "panda_seds_reach"}


def test_lasa_seds_example(tmp_path):
    module = load_example("lasa_seds")
    args = [
        "--headless",
        "--shapes",
        "Worm",
        "--objectives",
        "likelihood",
        "--random-starts",
        "10",
        "--out",
        str(tmp_path),
    ]
    assert module.main(args) in (0, None)
    assert any(tmp_path.glob("*.png")) and any(tmp_path.glob("*.json"))


def test_panda_seds_reach_example(tmp_path, capsys):
    module = load_example("panda_seds_reach")
    assert module.main(["--headless", "--out", str(tmp_path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["reached"] and not summary["collision"]
    assert (tmp_path / "panda_reach_seds.npz").is_file()
