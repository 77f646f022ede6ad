"""Output folders are all-or-nothing; depth lists parse as documented."""

import pytest

from phantoms import SceneError
from sonofem.cli import parse_depths
from sonofem.io.output import staged_directory


def test_staged_directory_appears_only_when_complete(tmp_path):
    out = tmp_path / "run"
    with staged_directory(out) as stage:
        (stage / "a.txt").write_text("1")
        assert not out.exists()  # nothing under the final name while writing
    assert (out / "a.txt").read_text() == "1"
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no staging left over


def test_failure_leaves_previous_results_untouched(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "old.txt").write_text("keep")
    with pytest.raises(KeyboardInterrupt), staged_directory(out, force=True) as stage:
        (stage / "new.txt").write_text("half")
        raise KeyboardInterrupt
    assert sorted(p.name for p in out.iterdir()) == ["old.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_existing_folder_refused_without_force(tmp_path):
    (tmp_path / "run").mkdir()
    with pytest.raises(SceneError, match="--overwrite"), staged_directory(tmp_path / "run"):
        pass


def test_force_replaces_existing_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "old.txt").write_text("x")
    with staged_directory(out, force=True) as stage:
        (stage / "new.txt").write_text("y")
    assert sorted(p.name for p in out.iterdir()) == ["new.txt"]


@pytest.mark.parametrize(
    "text, expected",
    [("0:4.5:0.5", [0.5 * i for i in range(10)]), ("0,2.5,4.5", [0, 2.5, 4.5]), ("1:1:1", [1])],
)
def test_parse_depths(text, expected):
    # stop is included: 0:4.5:0.5 is the thesis's 0..4.5 mm in 0.5 mm steps (10 frames)
    assert parse_depths(text) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("text", ["0:4:0", "a,b", "4:0:1", "-1,2"])
def test_parse_depths_rejects(text):
    with pytest.raises(SceneError, match="--depths"):
        parse_depths(text)
