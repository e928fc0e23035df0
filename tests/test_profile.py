import pytest
import yaml

from rbcnc.machine.profile import ProfileError, builtin_names, load_profile


def test_builtin_profile_carries_the_paper_and_the_register_map():
    profile = load_profile("jing2023")
    rolls = profile.rolls
    assert (rolls.upper_diameter, rolls.lower_diameter, rolls.side_diameter, rolls.inclination_deg) == (200, 200, 104, 25)
    assert (rolls.x0, rolls.travel, rolls.accuracy) == (190, 60, 0.01)
    assert (profile.axes["X1"].max, profile.axes["X1"].rate, profile.axes["X1"].accel) == (60, 10, 50)
    assert (profile.axes["Z"].min, profile.axes["Z"].max, profile.axes["Z"].rate, profile.axes["Z"].accel) == (-5000, 5000, 100, 200)
    assert (profile.axes["U"].max, profile.axes["U"].rate, profile.axes["P"].max, profile.axes["P"].rate) == (40, 20, 20, 10)
    assert profile.feeding_minimum == 2
    assert profile.link.bases == {"Z": 0, "X1": 32, "X2": 64, "U": 96, "P": 128}
    assert profile.link.offsets["statusword"] == 1 and profile.link.offsets["actual"] == 10
    assert profile.link.high_word_first and profile.link.unit == 1
    assert "jing2023" in builtin_names()


def _write(tmp_path, change):
    doc = yaml.safe_load(open(load_profile().source))
    change(doc)
    path = tmp_path / "machine.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda d: d["rolls"].pop("side_diameter"), "rolls.side_diameter"),
        (lambda d: d["axes"]["X1"].update(max="sixty"), "axes.X1.max"),
        (lambda d: d["axes"]["Z"].update(max=-6000), "axes.Z.max"),
        (lambda d: d["clamp"].update(default_force=50), "clamp.default_force"),
        (lambda d: d.pop("link"), "link"),
        (lambda d: d["link"]["bases"].pop("U"), "link.bases.U"),
        (lambda d: d.update({"rbcnc-machine": 7}), "rbcnc-machine"),
    ],
)
def test_bad_profile_names_file_and_field(tmp_path, change, field):
    path = _write(tmp_path, change)
    with pytest.raises(ProfileError) as caught:
        load_profile(path)
    assert path in str(caught.value) and f"'{field}'" in str(caught.value)


def test_unknown_profile_and_broken_yaml(tmp_path):
    with pytest.raises(ProfileError, match="unknown machine 'nope'"):
        load_profile("nope")
    broken = tmp_path / "broken.yaml"
    broken.write_text("rolls: [1, 2\n")
    with pytest.raises(ProfileError, match=r"broken.yaml:\d+:\d+: not valid YAML"):
        load_profile(str(broken))


def test_another_register_map_comes_from_the_profile(tmp_path):
    path = _write(tmp_path, lambda d: d["link"].update(bases={"Z": 1000, "X1": 1100, "X2": 1200, "U": 1300, "P": 1400}, word_order="low_first"))
    profile = load_profile(path)
    assert profile.link.bases["X2"] == 1200 and not profile.link.high_word_first
