"""Bad input to the ``pickstation`` CLI, one table row each: every row must exit 2 with one
line on stderr that names what is valid, no traceback, and nothing written or changed.

Rows run in-process (``main``) with the file descriptors captured, so Drake's own output
would show too; a few also run as a real process.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from station.cli.main import main

TINY = "clutter: {settle_time: 0.1}, simulation_duration: 0.1"
DATAGEN = "num_scenes: 1\nobjects_per_scene: 1\nsettle_time: 0.1\nviews: {count: 0}\n"

# (args with {tmp} for the test folder, fragment of the one error line)
ROWS = [
    # --out that cannot be written: refused before anything is built
    (["scene", "--out", "{tmp}/afile"], "is an existing file, not a folder"),
    (["scene", "--out", "{tmp}/afile/sub"], "cannot be created: '{tmp}/afile' is a file"),
    (["scene", "--out", "{tmp}/readonly"], "is a folder that is not writable"),
    (["scene", "--out", "{tmp}/readonly/new"], "cannot be created: folder '{tmp}/readonly'"),
    (["scene", "--out", "{tmp}/notes"], "not a previous scene output"),
    (["datagen", "--config", "{tmp}/dg.yaml", "--out", "{tmp}/afile"], "is an existing file"),
    (["datagen", "--config", "{tmp}/dg.yaml", "--out", "{tmp}/readonly"], "not writable"),
    (["bench", "station", "--quick", "--json", "{tmp}/notes"], "--json '{tmp}/notes' is a folder"),
    (["bench", "station", "--json", "{tmp}/afile/x.json"], "cannot be created"),
    (["bench", "station", "--json", "{tmp}/readonly/x.json"], "is not writable"),
    (["eval", "grasps", "--grasps", "{tmp}/afile", "--json", "{tmp}/notes"], "is a folder"),
    (["eval", "grasps", "--grasps", "{tmp}/afile", "--png", "{tmp}/readonly/p.png"], "writable"),
    # ports and seeds
    (["scene", "--meshcat-port", "-1"], "must be 0 (any free port) or 1024..65535, got '-1'"),
    (["scene", "--meshcat-port", "99999"], "must be 0 (any free port) or 1024..65535"),
    (["scene", "--meshcat-port", "80"], "1024..65535"),
    (["scene", "--scenario-text", "{random_seed: -1}"], "0 <= random_seed <= 4294967295"),
    (["datagen", "--config", "{tmp}/dg.yaml", "--config-text", "{seed: -3}"], "0 <= seed"),
    # values that corrupt data
    (
        ["scene", "--scenario-text", "{cameras: [{depth_noise: {sigma_base: -0.001}}]}"],
        "depth_noise.sigma_base must be a finite number >= 0",
    ),
    (
        ["scene", "--scenario-text", "{cameras: [{depth_noise: {dropout: 2}}]}"],
        "depth_noise.dropout must be a number with 0 <= dropout < 1",
    ),
    (
        ["datagen", "--config", "{tmp}/dg.yaml", "--config-text", "{depth_noise: {dropout: 2}}"],
        "0 <= dropout < 1",
    ),
    (
        ["datagen", "--config", "{tmp}/dg.yaml", "--config-text", "{settle_time: .nan}"],
        "settle_time must be a finite number >= 0",
    ),
    (["scene", "--scenario-text", "{clutter: {settle_time: .nan}}"], "settle_time must be a"),
    (["scene", "--scenario-text", "{clutter: {drop_height: .inf}}"], "0 <= drop_height <= 1"),
    (["scene", "--scenario-text", "{gripper: {kp: .nan}}"], "gripper.kp must be a positive"),
    (["scene", "--scenario-text", "{arm: {kd: [1, 1, 1, 1, 1, .nan]}}"], "6 finite numbers"),
    (
        [
            "scene",
            "--scenario-text",
            "{objects: [{category: mug, X_WO: {translation: [.nan, 0, 0]}}]}",
        ],
        "objects[0].X_WO must be a pose of finite numbers",
    ),
    (["scene", "--scenario-text", "{clutter: {region: [2, 3, 0, 1]}}"], "is off the table"),
    (
        ["scene", "--scenario-text", "{objects: [!MeshObject {file: {tmp}/box.obj, scale: 8}]}"],
        "is larger than clutter.region",
    ),
    # counts that cannot fit
    (
        ["scene", "--scenario-text", "{clutter: {random_objects: 10000}}"],
        "cannot fit clutter.region",
    ),
    (
        ["scene", "--scenario-text", "{objects: [], clutter: {random_objects: 40}}"],
        "objects to drop cannot settle in clutter.region",
    ),
    (
        ["datagen", "--config", "{tmp}/dg.yaml", "--config-text", "{objects_per_scene: 5000}"],
        "cannot fit clutter.region",
    ),
    # detectors: names, configs, outputs (refused before the scene is simulated)
    (["detect", "--detector", "nope"], "detector 'nope' is not registered; valid: antipodal"),
    # the pick pipeline and the closed loop (refused before a scene is built)
    (["clear", "--scenes", "0"], "--scenes must be >= 1"),
    (["clear", "--workers", "0"], "--workers must be >= 1"),
    (["clear", "--detector", "nope"], "detector 'nope' is not registered"),
    (["clear", "--grasps", "{tmp}/missing.npy"], "does not exist"),
    (["clear", "--out", "{tmp}/notes"], "not a previous clear output"),
    (["track", "--out", "{tmp}/notes"], "not a previous track output"),
    (["track", "--workers", "0"], "--workers must be >= 1"),
    (["track", "--track-config-text", "{velocity_window: 1}"], "velocity_window must be an"),
    (["track", "--track-config-text", "{min_visible: 1.5}"], "min_visible must be in [0.0, 1.0]"),
    (["track", "--track-config-text", "{bogus_key: 1}"], "bogus_key"),
    (["track", "--track-config", "{tmp}/missing.yaml"], "does not exist"),
    (["train", "gpnet", "--data", "{tmp}/nope", "--out", "{tmp}/x"], "not a datagen output"),
    (["bench", "pick", "--scenes", "0"], "--scenes must be >= 1"),
    (["bench", "pick", "--detector", "nope"], "detector 'nope' is not registered"),
    (["bench", "detect", "--detector-config-text", "{depths: [0.01]}"], "exactly one --detector"),
    (["bench", "detect", "--card", "{tmp}/missing.json"], "is not a checkpoint card"),
    (
        ["bench", "detect", "--card", "{tmp}/any.json", "--no-trials"],
        "drop --no-trials",
    ),
    (["detect", "--config", "{tmp}/missing.yaml"], "does not exist"),
    (["detect", "--config-text", "{num_seeds: -1}"], "num_seeds must be an integer >= 1"),
    (["detect", "--config-text", "{num_seeds: [}"], "is not valid YAML"),
    (["detect", "--config-text", "{bogus_key: 1}"], "bogus_key"),
    (["detect", "--config-text", "{cloud: {workspace: [1, 0, 0, 1, 0, 1]}}"], "each max > min"),
    (["detect", "--out", "{tmp}/afile"], "is an existing file, not a folder"),
    (["detect", "--out", "{tmp}/notes"], "not a previous detect output"),
    (["detect", "--scenario-text", "{cameras: []}"], "the scenario has no cameras"),
    (["eval", "grasps"], "give either --grasps FILE.npy or --detector NAME"),
    (["eval", "grasps", "--detector", "nope"], "detector 'nope' is not registered"),
    (
        ["eval", "grasps", "--detector", "antipodal", "--grasps", "{tmp}/afile"],
        "give either --grasps FILE.npy or --detector NAME",
    ),
    # training
    (["train", "ngs", "--data", "{tmp}/notes", "--out", "{tmp}/t"], "is not a datagen output"),
    (
        ["train", "ngs", "--data", "{tmp}/fakeds", "--out", "{tmp}/afile"],
        "is an existing file, not a folder",
    ),
    (
        [
            "train",
            "ngs",
            "--data",
            "{tmp}/fakeds",
            "--out",
            "{tmp}/t",
            "--config-text",
            "{epochs: 0}",
        ],
        "epochs must be an integer >= 1",
    ),
    (
        [
            "train",
            "ngs",
            "--data",
            "{tmp}/fakeds",
            "--out",
            "{tmp}/t",
            "--config-text",
            "{net: {widths: [8, 16]}}",
        ],
        "widths must be four channel counts",
    ),
    (
        ["train", "ngs", "--data", "{tmp}/fakeds", "--out", "{tmp}/notes"],
        "not a previous training output",
    ),
    (["train", "ghm", "--data", "{tmp}/notes", "--out", "{tmp}/t"], "is not a datagen output"),
    (
        [
            "train",
            "ghm",
            "--data",
            "{tmp}/fakeds",
            "--out",
            "{tmp}/t",
            "--config-text",
            "{net: {downsample: 3}}",
        ],
        "downsample must be 1, 2, 4 or 8",
    ),
    (
        ["detect", "--detector", "ngs", "--config-text", "{centers: grid}"],
        "centers must be one of heatmap, fps",
    ),
]


def _snapshot(root: Path) -> dict[str, tuple]:
    """Every path under ``root`` with its mode and, for files, its bytes."""
    out = {}
    for p in sorted(root.rglob("*")):
        st = p.lstat()
        out[str(p.relative_to(root))] = (st.st_mode, p.read_bytes() if p.is_file() else None)
    return out


@pytest.fixture
def workdir(tmp_path):
    """A folder with a file, a read-only folder, a non-scene folder, a datagen config, a
    stand-in dataset folder, a 10 cm box mesh, and a previous scene output that bad runs must
    leave as it was."""
    import trimesh

    (tmp_path / "afile").write_text("keep me\n")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("not a scene\n")
    (tmp_path / "dg.yaml").write_text(DATAGEN)
    (tmp_path / "fakeds").mkdir()
    (tmp_path / "fakeds" / "dataset.json").write_text("{}\n")
    trimesh.creation.box(extents=[0.1, 0.1, 0.1]).export(tmp_path / "box.obj")
    prev = tmp_path / "prev"
    prev.mkdir()
    (prev / "poses.json").write_text('{"old": true}\n')
    (prev / "scenario.yaml").write_text("old: true\n")
    ro = tmp_path / "readonly"
    ro.mkdir()
    ro.chmod(0o555)
    immutable = False
    if os.geteuid() == 0:  # root writes through 0555: make it immutable instead
        immutable = subprocess.run(["chattr", "+i", str(ro)], capture_output=True).returncode == 0
    if os.access(ro, os.W_OK):
        pytest.skip("cannot make a read-only folder here")
    yield tmp_path
    if immutable:
        subprocess.run(["chattr", "-i", str(ro)], check=True)
    ro.chmod(0o755)


def _args(row_args: list[str], tmp: Path) -> list[str]:
    args = [a.replace("{tmp}", str(tmp)) for a in row_args]
    if args[0] == "scene" and "--out" not in args:
        args += ["--out", str(tmp / "prev")]  # an existing output that must stay unchanged
    if args[0] == "scene":
        args += ["--quiet", "--no-replay"]
    if args[0] == "detect" and "--out" not in args:
        args += ["--out", str(tmp / "detect_new")]  # never the default folder in the cwd
    if args[0] == "datagen" and "--out" not in args:
        args += ["--out", str(tmp / "dataset")]
    return args


@pytest.mark.parametrize(("args", "fragment"), ROWS, ids=[" ".join(r[0])[:60] for r in ROWS])
def test_bad_input_is_one_line_exit_2_nothing_written(workdir, capfd, args, fragment):
    before = _snapshot(workdir)
    argv = _args(args, workdir)
    try:
        code = main(argv)
    except SystemExit as e:  # argparse errors exit from the parser
        code = e.code
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith("pickstation: error: ")
    assert fragment.replace("{tmp}", str(workdir)) in lines[0]
    assert "Traceback" not in err
    assert _snapshot(workdir) == before


@pytest.mark.parametrize("row", [0, 12, 15, 28])
def test_bad_input_in_a_real_process(workdir, row):
    args, fragment = ROWS[row]
    before = _snapshot(workdir)
    proc = subprocess.run(
        [sys.executable, "-m", "station.cli", *_args(args, workdir)],
        capture_output=True,
        text=True,
        cwd=workdir,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert fragment.replace("{tmp}", str(workdir)) in lines[0]
    assert _snapshot(workdir) == before


def test_scene_replaces_a_previous_output_only_when_done(tmp_path):
    out = tmp_path / "scene"
    out.mkdir()
    (out / "poses.json").write_text("{}")
    (out / "scenario.yaml").write_text("left_over: true\n")
    (out / "stale_camera_rgb.png").write_text("from an earlier run with another camera")
    assert main(["scene", "--scenario-text", "{" + TINY + "}", "--out", str(out), "--quiet"]) == 0
    assert not (out / "stale_camera_rgb.png").exists()  # the folder was replaced as a whole
    assert (out / "scene_camera_rgb.png").is_file()
    assert "left_over" not in (out / "scenario.yaml").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene"]  # no temporary folders left


def test_a_failing_scene_leaves_its_output_folder_as_it_was(tmp_path, monkeypatch):
    import station.scene_job as job

    out = tmp_path / "new" / "scene"

    def broken_capture(*args, **kwargs):
        raise OSError(28, "No space left on device", "scene_camera_rgb.png")

    monkeypatch.setattr(job, "capture_camera", broken_capture)
    code = main(["scene", "--scenario-text", "{" + TINY + "}", "--out", str(out), "--quiet"])
    assert code == 2
    assert list(tmp_path.iterdir()) == []  # neither the folder nor its parent stays behind
